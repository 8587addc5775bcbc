"""The committed ``generated/`` sources are exactly what ``flaregen generate doublet`` emits."""

from __future__ import annotations

from pathlib import Path

from flaregen.cli import main

COMMITTED = Path(__file__).resolve().parent.parent / "generated"


def test_committed_generated_sources_are_current(tmp_path, capsys):
    assert main(["generate", "doublet", "--out", str(tmp_path)]) == 0
    fresh = {p.name: p.read_bytes() for p in tmp_path.glob("*.cpp")}
    committed = {p.name: p.read_bytes() for p in COMMITTED.glob("*.cpp")}
    assert "registry.cpp" in fresh and len(fresh) == 49  # 4 paths x 12 wavelengths + registry
    assert sorted(committed) == sorted(fresh), "regenerate with: flaregen generate doublet"
    stale = [name for name in fresh if fresh[name] != committed[name]]
    assert not stale, f"stale generated sources {stale}; regenerate: flaregen generate doublet"
