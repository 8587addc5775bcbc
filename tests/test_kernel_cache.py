"""Kernel sets are keyed by optical content: renaming, re-describing or re-coating a lens
rebuilds nothing; ghost selection by estimated intensity."""

from __future__ import annotations

import dataclasses
import importlib

import pytest

import flaregen as fg
from flaregen.errors import OptionError
from flaregen.ghosts import path_transmission
from flaregen.kernels import lens_paths
from flaregen.lens import Coating
from flaregen.lens.identity import optical_key
from flaregen.render import PointLight, render_scene

OPTIONS = {"width": 64, "height": 36, "wavelengths": 2}


def test_name_description_and_coating_do_not_change_the_optical_key(double_gauss):
    renamed = dataclasses.replace(double_gauss, name="other", description="a new text",
                                  source="elsewhere.toml")
    coated = dataclasses.replace(double_gauss, surfaces=tuple(
        dataclasses.replace(s, coating=Coating()) for s in double_gauss.surfaces))
    assert optical_key(renamed) == optical_key(coated) == optical_key(double_gauss)
    thicker = dataclasses.replace(double_gauss, surfaces=(
        dataclasses.replace(double_gauss.surfaces[0], thickness=9.0),
        *double_gauss.surfaces[1:]))
    assert optical_key(thicker) != optical_key(double_gauss)


def test_renamed_or_recoated_lens_derives_and_compiles_nothing(doublet, monkeypatch):
    first = render_scene(doublet, PointLight(1, 1), **OPTIONS)
    renamed = dataclasses.replace(doublet, name="renamed", description="described anew")
    coated = dataclasses.replace(doublet, surfaces=tuple(
        dataclasses.replace(s, coating=Coating()) for s in doublet.surfaces))

    def no_derivation(*args, **kwargs):
        raise AssertionError("the kernels were derived again")

    kernels = importlib.import_module("flaregen.render.stages.kernels")
    monkeypatch.setattr(kernels, "lens_kernels", no_derivation)
    again = render_scene(renamed, PointLight(1, 1), **OPTIONS)
    assert (again.image == first.image).all()
    recoated = render_scene(coated, PointLight(1, 1), **OPTIONS)
    # same kernels, other transmission: the ghosts change, the primary image hardly
    assert recoated.ghost_image.sum() < first.ghost_image.sum()


def test_other_fstops_derive_and_compile_nothing(double_gauss, monkeypatch):
    """Stopping down changes only the stop: one kernel set serves every f-number (the
    renderer clips the kernels' stop outputs with the stop it renders)."""
    options = {"width": 96, "height": 54, "wavelengths": 1, "ghosts": ((4, 2),)}
    wide = render_scene(double_gauss, PointLight(5, 2.5), fstop=8.0, **options)
    kernels = importlib.import_module("flaregen.render.stages.kernels")

    def no_derivation(*args, **kwargs):
        raise AssertionError("the kernels were derived again")

    monkeypatch.setattr(kernels, "lens_kernels", no_derivation)
    narrow = render_scene(double_gauss, PointLight(5, 2.5), fstop=16.0, **options)
    assert 0 < narrow.image.sum() < wide.image.sum()


def test_ghost_selection_keeps_the_brightest(double_gauss):
    every = lens_paths(double_gauss, primary=False, bounces=(4,))
    top = lens_paths(double_gauss, primary=False, bounces=(4,), select="top:50")
    assert len(every) > 1000 and len(top) == 50
    brightness = sorted((path_transmission(double_gauss, g, 550.0) for g in every),
                        reverse=True)
    assert min(path_transmission(double_gauss, g, 550.0) for g in top) == brightness[49]
    relative = lens_paths(double_gauss, primary=False, bounces=(2,), select="min:0.5")
    best = max(path_transmission(double_gauss, g, 550.0) for g in relative)
    assert all(path_transmission(double_gauss, g, 550.0) >= 0.5 * best for g in relative)
    for bad in ("top:x", "min:-1", "top:1.5", "brightest"):
        with pytest.raises(OptionError, match="ghost selection"):
            lens_paths(double_gauss, select=bad)


def test_structures_are_shared_across_wavelengths_after_pruning(double_gauss):
    systems = fg.lens_kernels(double_gauss, degree=3, wavelengths=4, prune=["bound:1e-3"],
                              ghosts=[(4, 2)], primary=False)
    structures = {tuple(map(bytes, (e.tobytes() for e in s.exponents)))
                  for s in systems.values()}
    assert len(systems) == 4 and len(structures) == 1
    sources = fg.generate(systems)
    assert len(sources.units) == 1
