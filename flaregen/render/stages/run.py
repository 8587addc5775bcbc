"""Stage 5, the run: a :class:`~.lights.PreparedRender` in, its layers and the native
renderer's raw statistics out (``cpp_runtime/fg_render.hpp``: pupil pre-pass, then the
raster or splat method, both cores; with ``exact`` the exact tracer runs natively instead of
the kernels). :func:`native_stats` turns the raw statistics into a render's."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...progress import Progress
from ..exact import exact_spec
from ..plan import RenderPlan

if TYPE_CHECKING:
    from .lights import PreparedRender

__all__ = ["native_stats", "run_native"]


def run_native(prepared: PreparedRender, plan: RenderPlan | None = None,
               progress: bool = False) -> tuple[list[np.ndarray], dict]:
    """The native render of ``plan`` (default: the prepared one): its layers and raw stats."""
    p = prepared
    plan = plan or p.plan
    exact = (exact_spec(p.lens, p.paths, plan.jobs, p.settings.fresnel == "angle")
             if p.settings.exact else None)
    with Progress(1, "render", enabled=progress) as bar:
        def report(done, total):
            bar.total = max(total, 1)
            bar.advance(done - bar.done)

        out = p.module.native.render(plan.config(), plan.jobs, plan.emitters, plan.probes,
                                     plan.spectra, plan.rgb, exact,
                                     report if progress else None, plan.reflectance,
                                     plan.texture)
        bar.advance(bar.total - bar.done)  # the core reports work as it starts, not the end
        return out


def native_stats(raw: dict, jobs: np.ndarray, paths: list) -> dict:
    """A pass's statistics from the native renderer's ``raw`` ones: totals, the ghosts'
    landing share and per-job counts."""
    evaluated, landed = np.asarray(raw["evaluated"]), np.asarray(raw["landed"])
    prepass = np.asarray(raw["prepass"])
    path_ids = jobs["path_id"]
    ghost = np.array([p is not None for p in paths], dtype=bool)[path_ids]
    ghost_evals = int(evaluated[ghost].sum() + prepass[ghost].sum())
    return {
        "kernel_seconds": raw["kernel_seconds"],
        "raster_seconds": raw["raster_seconds"],
        "accumulate_seconds": raw["accumulate_seconds"], "threads": raw["threads"],
        "prepass_seconds": raw.get("prepass_seconds", 0.0),
        "tree_seconds": raw.get("tree_seconds", 0.0),
        "busy_seconds": raw.get("busy_seconds", 0.0),
        "busiest_thread_seconds": raw.get("busiest_thread_seconds", 0.0),
        "evaluated": int(evaluated.sum()), "prepass": int(prepass.sum()),
        "landed": int(landed.sum()), "outside": int(np.sum(raw["outside"])),
        "triangles": int(np.sum(raw["triangles"])), "splats": int(np.sum(raw["splats"])),
        "pixels": int(np.sum(raw["pixels"])),
        "ghost_evaluated": ghost_evals, "ghost_landed": int(landed[ghost].sum()),
        "ghost_landing_share": float(landed[ghost].sum() / ghost_evals) if ghost_evals else 0.0,
        "per_job": _per_job(paths, path_ids, jobs["wavelength_nm"], evaluated, landed, prepass,
                            raw["triangles"], raw["pixels"]),
    }


def _per_job(paths: list, path_ids, wavelengths, *counts) -> list[dict]:
    """Each job's path, wavelength and counts (evaluated, landed, prepass, triangles,
    pixels) as Python numbers (columns converted whole: a 552-job frame's 1.5 ms in 0.3)."""
    columns = [np.asarray(c, dtype=np.int64).tolist() for c in counts]
    return [{"path": paths[p], "wavelength_nm": w, "evaluated": e, "landed": la, "prepass": q,
             "triangles": t, "pixels": px}
            for p, w, e, la, q, t, px in zip(path_ids.tolist(),
                                             np.asarray(wavelengths, dtype=float).tolist(),
                                             *columns, strict=True)]
