"""The command line: subcommands, help, and one-line errors (exit 2) for bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest

from flaregen.cli import main

GOOD = """
name = "test"
[[surfaces]]
radius = 50.0
thickness = 5.0
medium = "N-BK7"
semi_aperture = 10.0
[[surfaces]]
radius = -50.0
thickness = 40.0
medium = "air"
semi_aperture = 10.0
"""


def _run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_lenses_and_ghosts(capsys):
    code, out, _ = _run(["lenses"], capsys)
    assert code == 0
    for name in ("doublet", "double-gauss", "cooke-triplet", "tessar"):
        assert name in out
    code, out, _ = _run(["ghosts", "doublet"], capsys)
    assert code == 0 and "(2, 0)" in out and "(1, 0)" in out and "(2, 1)" in out


@pytest.mark.parametrize("edit,fragments", [
    (lambda t: t.replace("thickness = 5.0", "thickness = -5.0"),
     ["surfaces[0]", "'thickness'", "-5.0"]),
    (lambda t: t.replace('"N-BK7"', '"N-BK77"'), ["surfaces[0]", "'medium'", "N-BK7"]),
    (lambda t: t.replace("semi_aperture = 10.0\n[[surfaces]]",
                         "semi_aperture = 55.0\n[[surfaces]]"),
     ["surfaces[0]", "'semi_aperture'", "55.0"]),
    (lambda t: t.replace("[[surfaces]]", "[[surfaces]", 1), ["not valid TOML"]),
])
def test_bad_lens_files_give_one_line_errors(tmp_path, capsys, edit, fragments):
    path = tmp_path / "lens.toml"
    path.write_text(edit(GOOD))
    code, _, err = _run(["info", str(path)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flaregen: error: ")
    assert str(path) in lines[0]
    for fragment in fragments:
        assert fragment in lines[0]


def test_missing_file(capsys, tmp_path):
    code, _, err = _run(["ghosts", str(tmp_path / "nope.toml")], capsys)
    assert code == 2 and "no such file" in err and "Traceback" not in err


def test_console_script_help_and_error_without_traceback(tmp_path):
    exe = [sys.executable, "-m", "flaregen.cli"]
    for sub in ("lenses", "info", "ghosts"):
        done = subprocess.run([*exe, sub, "--help"], capture_output=True, text=True)
        assert done.returncode == 0 and "usage" in done.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace('"N-BK7"', '"glass?"'))
    done = subprocess.run([*exe, "ghosts", str(bad)], capture_output=True, text=True)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "glass?" in done.stderr


@pytest.mark.parametrize("argv,fragment", [
    (["render", "--seed", "-1", "--quiet"], "seed"),
    (["render", "--threshold", "1", "--quiet"], "threshold"),
    (["render", "--light", "inf,0", "--quiet"], "finite"),
    (["render", "--light", "nan,0", "--quiet"], "finite"),
    (["render", "--prune", "bake:x=0", "--quiet"], "bake is not a render pass"),
    (["render", "--iris-rotation", "nan", "--quiet"], "iris rotation"),
    (["render", "--threads", "100000", "--quiet"], "threads"),
    (["accuracy", "doublet", "--wavelength", "100", "--quiet"], "nm in 200..2500"),
    (["ghosts", "doublet", "--wavelength", "-5"], "wavelength must be a number of nm"),
    (["accuracy", "doublet", "--samples", "0"], "samples must be an integer in 1..1000000"),
    (["ghosts", "doublet", "--bounces", "8"], "--bounces"),
    (["bench", "--ghost", "a,b"], "--ghost"),
    (["bench", "--ghost", "5,9", "--quiet"], "does not exist"),
    (["report", "pruning", "doublet", "--keep", "5"], "(0, 1]"),
])
def test_bad_options_are_one_line_errors(argv, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse rejects malformed values itself, with exit 2
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err
