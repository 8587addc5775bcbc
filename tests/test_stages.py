"""The render's stages: each imports only earlier ones, a render checks its settings and
computes its wavelengths once, and the stages' values are frozen."""

from __future__ import annotations

import ast
import dataclasses
import importlib
from pathlib import Path

import numpy as np
import pytest

from flaregen.render import PointLight, RenderSettings, render_scene
from flaregen.render.driver import prepare_render

STAGES = Path(__file__).parent.parent / "flaregen" / "render" / "stages"
# the stage order, which is the import order: a stage imports only those before it
ORDER = ["values", "optics", "layers", "kernels", "jobs", "lights", "run", "bursts", "outputs"]
TINY = {"width": 32, "height": 18, "wavelengths": 3, "samples": 2000, "exact": True,
        "ghosts": ((2, 1),)}


def _stage_imports(name: str) -> set[str]:
    """The sibling stages ``name`` imports at run time (not under ``if TYPE_CHECKING``)."""
    tree = ast.parse((STAGES / f"{name}.py").read_text())
    found = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            found.add(node.module)
    return found


def test_every_stage_module_is_in_the_order_and_imports_only_earlier_ones():
    assert {p.stem for p in STAGES.glob("*.py")} - {"__init__"} == set(ORDER)
    for i, name in enumerate(ORDER):
        later = _stage_imports(name) - set(ORDER[:i])
        assert not later, f"stages/{name}.py imports {sorted(later)}, which come after it"


def test_a_render_checks_its_settings_and_computes_its_wavelengths_once(doublet, monkeypatch):
    optics = importlib.import_module("flaregen.render.stages.optics")
    calls = {"validated": 0, "wavelengths": 0}
    validated, wavelengths = RenderSettings.validated, optics.render_wavelengths

    def counted_validated(self):
        calls["validated"] += 1
        return validated(self)

    def counted_wavelengths(count):
        calls["wavelengths"] += 1
        return wavelengths(count)

    monkeypatch.setattr(RenderSettings, "validated", counted_validated)
    monkeypatch.setattr(optics, "render_wavelengths", counted_wavelengths)
    result = render_scene(doublet, PointLight(1, 1), starburst=1e-3, layers=2, **TINY)
    assert calls == {"validated": 1, "wavelengths": 1}
    assert result.metadata["wavelengths_nm"] == "440,550,660"


def test_the_prepared_render_is_frozen_and_its_wavelengths_read_only(doublet):
    prepared = prepare_render(doublet, PointLight(1, 1), **TINY)
    with pytest.raises(dataclasses.FrozenInstanceError):
        prepared.paths = []
    np.testing.assert_array_equal(prepared.wavelengths, [440.0, 550.0, 660.0])
    with pytest.raises(ValueError, match="read-only"):
        prepared.wavelengths[0] = 500.0
