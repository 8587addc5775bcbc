"""The typed render plan: every check refuses its bad value before any native call, and the
native entry point survives random and inconsistent plans."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from flaregen.errors import OptionError
from flaregen.render import PointLight
from flaregen.render.driver import prepare_render, run_native
from flaregen.render.plan import RenderPlan


@pytest.fixture(scope="module")
def prepared(doublet):
    return prepare_render(doublet, PointLight(2, 1), width=64, height=36, wavelengths=2)


def _shapes(p):
    return [(k.n_inputs, k.n_outputs) for k in p.module.kernels]


def _with_job(plan: RenderPlan, field: str, value) -> RenderPlan:
    jobs = plan.jobs.copy()
    if field.endswith("]"):
        name, index = field[:-1].split("[")
        jobs[0][name][int(index)] = value
    else:
        jobs[0][field] = value
    return dataclasses.replace(plan, jobs=jobs)


def _with_emitter(plan: RenderPlan, field: str, value) -> RenderPlan:
    emitters = plan.emitters.copy()
    emitters[0][field] = value
    return dataclasses.replace(plan, emitters=emitters)


BAD = [
    ("grid.width", lambda p: dataclasses.replace(p, grid=dataclasses.replace(p.grid, width=0))),
    ("grid.height", lambda p: dataclasses.replace(p, grid=dataclasses.replace(p.grid,
                                                                              height=10**6))),
    ("grid.pixel_mm", lambda p: dataclasses.replace(p, grid=dataclasses.replace(
        p.grid, pixel_mm=float("nan")))),
    ("iris.blades", lambda p: dataclasses.replace(p, iris=dataclasses.replace(p.iris, blades=2))),
    ("iris.rotation", lambda p: dataclasses.replace(p, iris=dataclasses.replace(
        p.iris, rotation_rad=float("inf")))),
    ("domain_radius", lambda p: dataclasses.replace(p, domain_radius=-1.0)),
    ("aperture_area", lambda p: dataclasses.replace(p, aperture_area=0.0)),
    ("prepass.coarse", lambda p: dataclasses.replace(p, prepass=dataclasses.replace(
        p.prepass, coarse=0))),
    ("prepass.coarse * prepass.fine", lambda p: dataclasses.replace(
        p, prepass=dataclasses.replace(p.prepass, coarse=128, fine=32))),
    ("prepass.scan", lambda p: dataclasses.replace(p, prepass=dataclasses.replace(
        p.prepass, scan=1))),
    ("prepass.fine_margin_mm", lambda p: dataclasses.replace(p, prepass=dataclasses.replace(
        p.prepass, fine_margin_mm=-1.0))),
    ("raster.max_depth", lambda p: dataclasses.replace(p, raster=dataclasses.replace(
        p.raster, max_depth=9))),
    ("raster.max_cell_px", lambda p: dataclasses.replace(p, raster=dataclasses.replace(
        p.raster, max_cell_px=0.0))),
    ("method", lambda p: dataclasses.replace(p, method="magic")),
    ("threads", lambda p: dataclasses.replace(p, threads=0)),
    ("packet", lambda p: dataclasses.replace(p, packet=0)),
    ("n_layers", lambda p: dataclasses.replace(p, n_layers=0)),
    ("seed", lambda p: dataclasses.replace(p, seed=-1)),
    ("rgb", lambda p: dataclasses.replace(p, rgb=p.rgb[:, :2])),
    ("spectra", lambda p: dataclasses.replace(p, spectra=np.full_like(p.spectra, np.nan))),
    ("jobs[0].kernel", lambda p: _with_job(p, "kernel", 10**6)),
    ("jobs[0].n_outputs", lambda p: _with_job(p, "n_outputs", 3)),
    ("jobs[0]: ", lambda p: _with_job(p, "n_outputs", int(p.jobs[0]["n_outputs"]) + 1)),
    ("jobs[0].wavelength_nm", lambda p: _with_job(p, "wavelength_nm", -5.0)),
    ("jobs[0].lambda_index", lambda p: _with_job(p, "lambda_index", 9)),
    ("jobs[0].transmission", lambda p: _with_job(p, "transmission", np.inf)),
    ("jobs[0].path_id", lambda p: _with_job(p, "path_id", 99)),
    ("jobs[0].layer", lambda p: _with_job(p, "layer", 5)),
    ("jobs[0].method", lambda p: _with_job(p, "method", 3)),
    ("jobs[0].out_x", lambda p: _with_job(p, "out_x", 40)),
    ("jobs[0].jac", lambda p: _with_job(p, "jac", 60)),
    ("jobs[0].n_stops", lambda p: _with_job(p, "n_stops", 9)),
    ("jobs[0].n_rims", lambda p: _with_job(p, "n_rims", 40)),
    ("emitters[0].group", lambda p: _with_emitter(p, "group", -1)),
    ("emitters[0].dx", lambda p: _with_emitter(p, "dx", 1.5)),
    ("emitters[0]: dx^2 + dy^2", lambda p: _with_emitter(_with_emitter(p, "dx", 0.8), "dy", 0.8)),
    ("emitters[0].jx", lambda p: _with_emitter(p, "jx", -1.0)),
    ("emitters[0].cos_in", lambda p: _with_emitter(p, "cos_in", 2.0)),
    ("emitters[0].samples", lambda p: _with_emitter(p, "samples", -3)),
]


@pytest.mark.parametrize("field,mutate", BAD, ids=[b[0] for b in BAD])
def test_each_plan_check_names_its_field(prepared, field, mutate, monkeypatch):
    bad = mutate(prepared.plan)
    calls = []
    monkeypatch.setattr(prepared.module.native, "render",
                        lambda *a, **k: calls.append(1), raising=False)
    with pytest.raises(OptionError, match=re.escape(f"render plan: {field}")):
        bad.check(_shapes(prepared))
    assert not calls


def test_the_checked_plan_renders(prepared):
    layers, stats = run_native(prepared)
    assert layers[0].shape == (36, 64, 3) and np.isfinite(layers[0]).all()
    assert sum(stats["evaluated"]) > 0


@pytest.mark.parametrize("trials", [150, pytest.param(1000, marks=pytest.mark.slow)])
def test_native_entry_survives_random_inconsistent_plans(prepared, trials):
    """Mutated plans straight into the native renderer (no Python checks): each is refused
    with a ValueError or renders finite images; none crashes the process."""
    rng = np.random.default_rng(12 + trials)
    native = prepared.module.native
    base = prepared.plan
    int_fields = ["kernel", "n_inputs", "n_outputs", "lambda_index", "path_id", "layer", "method",
                  "out_x", "out_y", "out_dx", "out_dy", "jac", "n_stops", "n_rims", "n_reflect"]
    refused = rendered = 0
    for trial in range(trials):
        config = base.config()
        jobs = base.jobs.copy()
        emitters = base.emitters.copy()
        probes = base.probes.copy()
        for _ in range(rng.integers(1, 4)):
            what = rng.integers(0, 5)
            if what == 0:
                key = rng.choice(sorted(config))
                config[key] = type(config[key])(rng.choice([-1, 0, 3, 10**6]))
            elif what == 1:
                jobs[rng.integers(len(jobs))][rng.choice(int_fields)] = rng.integers(-5, 80)
            elif what == 2:
                j = rng.integers(len(jobs))
                jobs[j]["stop_cols"][rng.integers(16)] = rng.integers(-3, 60)
                jobs[j]["rim_cols"][rng.integers(32)] = rng.integers(-3, 60)
                jobs[j]["cos_cols"][rng.integers(6)] = rng.integers(-3, 60)
                jobs[j]["reflect_rows"][rng.integers(6)] = rng.integers(-3, 10**4)
            elif what == 3:
                emitters[0][rng.choice(["dx", "dy", "jx", "cos_in"])] = rng.choice(
                    [np.nan, -2.0, 0.5, 1e300])
                emitters[0]["group"] = rng.integers(-2, 4)
            else:
                probes[0]["group"] = rng.integers(-2, 4)
        config["width"], config["height"] = min(abs(config["width"]), 64) or 1, \
            min(abs(config["height"]), 36) or 1
        config["threads"] = min(max(config["threads"], -1), 2)
        try:
            layers, _ = native.render(config, jobs, emitters, probes, base.spectra, base.rgb,
                                      None, None, base.reflectance, base.texture)
        except (ValueError, RuntimeError, OverflowError, TypeError):
            refused += 1
            continue
        rendered += 1
        assert all(np.isfinite(layer).all() for layer in layers), trial
    assert refused > trials // 10 and rendered > trials // 100, (refused, rendered)
