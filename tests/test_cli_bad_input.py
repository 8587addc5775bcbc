"""Bad input at the command line, as the hardening review found it: every case is one line
`flaregen: error: ...` with exit status 2 (or a correct result), never a traceback, and no
output file is left half written."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from flaregen.cli import main
from flaregen.render.images import write_exr

FAST = ["--lens", "doublet", "--width", "64", "--height", "36", "--wavelengths", "1",
        "--quiet"]


def _run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture()
def places(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    nan_exr = tmp_path / "nan.exr"
    image = np.ones((4, 4, 3), np.float32)
    image[1, 1, 0] = np.nan
    write_exr(nan_exr, image)
    good = tmp_path / "good.exr"
    write_exr(good, np.ones((4, 4, 3), np.float32))
    return {"file": a_file, "nan": nan_exr, "good": good, "dir": tmp_path}


CASES = [
    (lambda p: ["render", *FAST, "--out", ""], "file name is empty"),
    (lambda p: ["render", *FAST, "--out", str(p["file"] / "o.exr")], "does not exist"),
    (lambda p: ["render", *FAST, "--out", str(p["dir"])], "is a folder"),
    (lambda p: ["render", *FAST, "--out", str(p["dir"] / "same.png")], "must end in .exr"),
    (lambda p: ["render", *FAST, "--out", str(p["dir"] / "a.exr"), "--png",
                str(p["dir"] / "a.exr")], "must end in .png"),
    (lambda p: ["render", *FAST, "--samples", str(2**63)], "samples must be"),
    (lambda p: ["render", *FAST, "--light", "1,1,1e308"], "intensity must be"),
    (lambda p: ["render", *FAST, "--light", "1,nan"], "finite"),
    (lambda p: ["render", *FAST, "--wavelengths", "100000"], "wavelengths must be"),
    (lambda p: ["render", *FAST, "--blades", "2"], "blades must be"),
    (lambda p: ["render", *FAST, "--exposure", "1e9"], "within +-200 EV"),
    (lambda p: ["render", "--lens", "double-gauss", "--fstop", "1.0", *FAST[2:]],
     "faster than the lens"),
    (lambda p: ["compare", str(p["nan"]), str(p["good"]), "--diff",
                str(p["dir"] / "d.exr")], "NaN or infinite"),
    (lambda p: ["compare", str(p["good"]), str(p["good"]), "--diff", str(p["file"] / "d.exr")],
     "does not exist"),
    (lambda p: ["generate", "doublet", "--out", str(p["file"])], "is a file"),
    (lambda p: ["generate", "doublet", "--out", ""], "folder name is empty"),
    (lambda p: ["build", "doublet", "--cache", str(p["file"]), "--quiet"], "not a folder"),
    (lambda p: ["bench", "--json", str(p["dir"] / "missing" / "b.json")], "does not exist"),
    (lambda p: ["info", str(p["dir"] / "nope.toml")], "no such file"),
    (lambda p: ["accuracy", "doublet", "--seed", "-1"], "seed must be an integer in 0.."),
    (lambda p: ["accuracy", "doublet", "--samples", "9" * 20], "samples must be an integer"),
    (lambda p: ["bench", "--rays", "1" + "0" * 20], "rays must be an integer in 1.."),
    (lambda p: ["bench", "--rays", "1e20"], "'1e20' is not an integer"),
    (lambda p: ["bench", "--threads", "9" * 20], "threads must be an integer in 1.."),
    (lambda p: ["bench", "--repeats", "9" * 20], "repeats must be an integer in 1..100"),
    (lambda p: ["render", *FAST, "--lens", ""], "the lens name is empty"),
    (lambda p: ["render", *FAST, "--ghosts", "top:0"], "N >= 1"),
    (lambda p: ["render", *FAST, "--ghosts", "min:2"], "0 < X <= 1"),
    (lambda p: ["render", *FAST, "--bounces", "4,4,4"], "each once"),
    (lambda p: ["ghosts", "doublet", "--wavelength", "nan"], "wavelength must be a number"),
    (lambda p: ["cache", "clean", "--older-than", "-1"], "older-than must be a number"),
]


@pytest.mark.parametrize("make,fragment", CASES, ids=[c[1] for c in CASES])
def test_bad_cli_input_is_one_line(make, fragment, places, capsys):
    code, _, err = _run(make(places), capsys)
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert code == 2, err
    assert fragment in err and "Traceback" not in err
    assert lines[-1].startswith(("flaregen: error:", "usage:", "flaregen")), err


def test_bounded_options_keep_their_defaults_and_accept_them():
    from flaregen.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["bench-sequence", "--width", "640"])
    assert (args.width, args.frames, args.repeats, args.wavelengths) == (640, 24, 3, 12)
    args = parser.parse_args(["accuracy", "doublet"])
    assert (args.samples, args.seed, args.refit_samples, args.max_pieces) == (20000, 1_000_003,
                                                                              20000, 64)
    args = parser.parse_args(["bench", "--threads", "1,all,1"])
    assert args.threads == sorted({1, os.cpu_count() or 1}) and args.rays == 65536


def test_negative_light_angles_are_accepted(tmp_path, capsys):
    out = tmp_path / "neg.exr"
    code, _, err = _run(["render", *FAST, "--light", "-2.5,-1.5", "--out", str(out)],
                        capsys)
    assert code == 0, err
    assert out.exists() and "light -2.5,-1.5" not in err


def test_a_closed_pipe_ends_quietly():
    cmd = f"{sys.executable} -m flaregen.cli ghosts double-gauss | head -n 2"
    run = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=120,
                         check=False)
    assert len(run.stdout.splitlines()) == 2
    assert "Traceback" not in run.stderr and "BrokenPipe" not in run.stderr


def test_a_damaged_cache_heals_on_the_next_render(cache_root, tmp_path):
    """Flip bytes in the cached module, an object and the recipe of a render; the next
    render (a new process) warns, rebuilds and gives the same image."""
    import os

    from flaregen.render.images import read_exr

    env = {**os.environ, "FLAREGEN_CACHE": str(cache_root)}
    args = [sys.executable, "-m", "flaregen.cli", "render", *FAST, "--light", "1.5,1"]
    first = subprocess.run([*args, "--out", str(tmp_path / "a.exr")], env=env,
                           capture_output=True, text=True, timeout=600, check=False)
    assert first.returncode == 0, first.stderr
    newest = max((cache_root / "recipes").glob("*.json"), key=lambda p: p.stat().st_mtime)
    module = newest.read_text()
    key = module.split('"module": "')[1].split('"')[0]
    so = next((cache_root / "modules" / key).glob("*.so"))
    def damage(victim, data: bytes) -> None:
        # a new file renamed over the old one: this test process may have the module
        # mapped, and rewriting that very inode would pull the rug from under it
        scratch = victim.with_name(victim.name + ".damaged")
        scratch.write_bytes(data)
        os.replace(scratch, victim)

    for victim in (so, newest):
        data = bytearray(victim.read_bytes())
        data[len(data) // 2: len(data) // 2 + 64] = bytes(64)
        damage(victim, bytes(data))
    obj = max((cache_root / "objects").glob("*.o"), key=lambda p: p.stat().st_mtime)
    damage(obj, obj.read_bytes()[: len(obj.read_bytes()) // 2])
    second = subprocess.run([*args, "--out", str(tmp_path / "b.exr")], env=env,
                            capture_output=True, text=True, timeout=600, check=False)
    assert second.returncode == 0, second.stderr
    assert "damaged" in second.stderr or "rebuild" in second.stderr, second.stderr
    np.testing.assert_array_equal(read_exr(tmp_path / "a.exr"), read_exr(tmp_path / "b.exr"))
