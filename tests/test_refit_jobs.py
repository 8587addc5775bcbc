"""Refits per path: joint accuracy against per-wavelength refits (both measured with the
exact tracer), the refit cache (a hit traces nothing, a damaged entry heals), results
independent of the number of worker processes; pipelined builds and their stage display."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest

import flaregen as fg
from flaregen.accuracy import measure_accuracy
from flaregen.build import build_recipe
from flaregen.codegen import generate
from flaregen.domain import _landing_samples
from flaregen.errors import CacheWarning
from flaregen.kernels import _shared_structure, kernel_name, render_wavelengths
from flaregen.passes.refit import refit, refit_wavelengths
from flaregen.poly.transfer import ghost_systems
from flaregen.progress import StageProgress
from flaregen.trace import TRACE_COUNTS
from flaregen.vignetting import clipping_events

REFIT = {"degree": 3, "wavelengths": 3, "ghosts": [(2, 0)], "primary": False,
         "prune": ["refit:300"]}


def _same(a: dict, b: dict) -> bool:
    return list(a) == list(b) and all(
        len(a[k].coefficients) == len(b[k].coefficients)
        and all(np.array_equal(x, y) for x, y in zip(a[k].coefficients, b[k].coefficients,
                                                     strict=True)) for k in a)


@pytest.mark.parametrize("path", [(2, 0), (2, 1)])
def test_joint_refit_is_as_accurate_as_one_refit_per_wavelength(doublet, path):
    wls = render_wavelengths(4)
    per = {kernel_name(path, k): s for k, s in enumerate(
        ghost_systems(doublet, path, 3, wls, rims=clipping_events(doublet, path)))}
    base = list(_shared_structure(per, [], doublet, unite=True).values())
    old = [refit(s, doublet, samples=3000) for s in base]
    new = refit_wavelengths(base, doublet, samples=6000)
    taylor = max(measure_accuracy(s, doublet, samples=2000).max_px for s in base)
    old_px = max(measure_accuracy(s, doublet, samples=2000).max_px for s in old)
    new_px = max(measure_accuracy(s, doublet, samples=2000).max_px for s in new)
    assert old_px < taylor  # refitting matters here at all
    assert new_px <= 1.5 * old_px + 0.01, (taylor, old_px, new_px)
    assert [s.info.wavelength_nm for s in new] == list(wls)


def test_refit_cache_hit_traces_nothing_and_a_damaged_entry_heals(doublet, tmp_path):
    fg.lens_kernels(doublet, **{**REFIT, "prune": None})  # rims traced and memoised
    _landing_samples.cache_clear()
    calls = TRACE_COUNTS["calls"]
    first = fg.lens_kernels(doublet, **REFIT, refit_workers=1, refit_cache=tmp_path)
    assert TRACE_COUNTS["calls"] > calls
    (entry,) = (tmp_path / "refits").glob("*.json")

    _landing_samples.cache_clear()
    calls = TRACE_COUNTS["calls"]
    again = fg.lens_kernels(doublet, **REFIT, refit_workers=1, refit_cache=tmp_path)
    assert TRACE_COUNTS["calls"] == calls
    assert _same(first, again)
    assert [s.info.passes for s in again.values()] == [s.info.passes for s in first.values()]

    damaged = tmp_path / "damaged.json"
    damaged.write_bytes(entry.read_bytes().replace(b"[", b"[1e3, ", 1))
    os.replace(damaged, entry)
    _landing_samples.cache_clear()
    with pytest.warns(CacheWarning, match="damaged cache entry"):
        healed = fg.lens_kernels(doublet, **REFIT, refit_workers=1, refit_cache=tmp_path)
    assert TRACE_COUNTS["calls"] > calls
    assert _same(first, healed)
    assert any((tmp_path / "quarantine").iterdir())
    calls = TRACE_COUNTS["calls"]
    fg.lens_kernels(doublet, **REFIT, refit_workers=1, refit_cache=tmp_path)
    assert TRACE_COUNTS["calls"] == calls  # stored again, verified


def test_refit_results_do_not_depend_on_the_worker_count(doublet):
    options = {**REFIT, "ghosts": [(2, 0), (2, 1)], "primary": True, "refit_cache": False}
    one = fg.lens_kernels(doublet, **options, refit_workers=1)
    two = fg.lens_kernels(doublet, **options, refit_workers=2)
    assert len(one) == 9 and _same(one, two)


def test_pipelined_build_compiles_units_ahead_and_shows_its_stages(doublet):
    stream = io.StringIO()
    seen = []
    form, dtype = "shared", "float64"  # structures that no other test builds

    def make(pipe):
        systems = fg.lens_kernels(doublet, degree=2, wavelengths=2, stage=pipe.stage,
                                  on_path=lambda s: pipe.kernels_ready(s, form, dtype))
        seen.extend(pipe.started)
        pipe.stage("generate", "")
        return generate(systems, form=form, dtype=dtype)

    with StageProgress("build", 4, stream=stream, delay=0) as bar:
        def stage(name, detail):
            seen.append(name)
            bar.stage(name, detail)
        module = build_recipe({"test": "pipelined", "lens": "doublet", "degree": 2,
                               "form": form, "dtype": dtype}, make, stage=stage,
                              pipelined=True)
    assert any(name.startswith("u_") for name in seen)  # a unit compiled ahead
    assert {"derive", "compile", "compiled", "generate", "link", "linked"} <= set(seen)
    text = stream.getvalue()
    assert "derive 1/4" in text and "compile" in text and "link" in text
    x = np.array([[1.0, 0.5, 0.01, 0.02]])
    reference = fg.lens_kernels(doublet, degree=2, wavelengths=2)["p_w00"].evaluate(x)
    assert np.allclose(module.evaluate("p_w00", x), reference, rtol=1e-9, atol=1e-9)
