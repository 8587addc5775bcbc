"""The committed ``generated/`` sources are exactly what ``flaregen generate doublet`` emits."""

from __future__ import annotations

from pathlib import Path

from flaregen.cli import main

COMMITTED = Path(__file__).resolve().parent.parent / "generated"


def test_committed_generated_sources_are_current(tmp_path, capsys):
    assert main(["generate", "doublet", "--out", str(tmp_path)]) == 0
    fresh = {p.name: p.read_bytes() for p in tmp_path.glob("*.cpp")}
    committed = {p.name: p.read_bytes() for p in COMMITTED.glob("*.cpp")}
    # one unit (every path and wavelength has the same degree-3 structure) and the registry
    assert "registry.cpp" in fresh and len(fresh) == 2
    assert sorted(committed) == sorted(fresh), "regenerate with: flaregen generate doublet"
    stale = [name for name in fresh if fresh[name] != committed[name]]
    assert not stale, f"stale generated sources {stale}; regenerate: flaregen generate doublet"


def test_cli_generate_options_and_build_a_folder(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["generate", "doublet", "--wavelengths", "1", "--degree", "5", "--form",
                 "shared", "--dtype", "float64", "--prune", "parity", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.glob("*.cpp"))
    units = [n for n in names if n.startswith("u_")]
    assert len(names) == 2 and "registry.cpp" in names and len(units) == 1
    text = (out / units[0]).read_text()
    assert "form shared, float64" in text
    assert '{"g2_0_w00", &fg_unit_table[0]' in (out / "registry.cpp").read_text()
    capsys.readouterr()
    assert main(["build", str(out), "--quiet"]) == 0
    first = capsys.readouterr().out
    assert "built 4 kernels" in first
    assert main(["build", str(out), "--quiet"]) == 0
    assert "cache hit" in capsys.readouterr().out


def test_cli_build_refuses_a_folder_without_registry(tmp_path, capsys):
    (tmp_path / "k_x.cpp").write_text("int x;\n")
    assert main(["build", str(tmp_path), "--quiet"]) == 2
    assert "no registry.cpp" in capsys.readouterr().err
