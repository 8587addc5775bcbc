"""The exact tracer as a render evaluator: the same output layout as a render kernel.

``--exact`` renders call this instead of the kernels, through the same renderer. Its outputs
follow :func:`flaregen.outputs.render_outputs`: the sensor ray, every stop crossing, the
squared hit radius at every other event of the path (so it clips at every rim, as the
tracer does), the incidence cosine at each reflection when asked, and the Jacobian by
central differences (for the raster method). Rays that miss a surface or are totally
internally reflected give NaN rows.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..lens.model import Lens
from ..outputs import OutputSpec, render_outputs
from ..path import path_events, reflection_events
from ..trace import trace
from ..vignetting import clipping_events
from .plan import MAX_RIMS

__all__ = ["JACOBIAN_STEP_MM", "exact_evaluator", "exact_outputs"]

JACOBIAN_STEP_MM = 1e-4


def exact_outputs(lens: Lens, path, incidence: bool = False
                  ) -> tuple[tuple[OutputSpec, ...], tuple[int, ...]]:
    """The exact evaluator's outputs for ``path`` and the events whose rims it reports
    (with ``incidence``, also the cosine at each of the path's reflections)."""
    events = path_events(lens, path)
    stop = lens.stop_index
    rims = tuple(k for k, ev in enumerate(events) if ev.surface != stop)
    if len(rims) > MAX_RIMS:
        warnings.warn(f"path {path}: {len(rims)} rims exceed {MAX_RIMS}; the exact render "
                      "clips at the rims that vignette it most", RuntimeWarning, stacklevel=2)
        rims = clipping_events(lens, path)[:MAX_RIMS]
    n_stop = sum(1 for ev in events if ev.surface == stop)
    cosines = reflection_events(lens, path) if incidence else ()
    return render_outputs(n_stop, rims, jacobian=True, incidence=cosines), rims


def _rows(lens: Lens, rays: np.ndarray, wavelength_nm: float, path, rims,
          cosines=()) -> np.ndarray:
    result = trace(lens, rays, wavelength_nm, ghost=path, clip=False, return_hits=True)
    stops = result.stop_points.reshape(len(rays), -1)
    r2 = [h[:, 0] ** 2 + h[:, 1] ** 2 for k, h in enumerate(result.hits) if k in rims]
    cos = [result.cosines[k] for k in cosines]
    out = np.column_stack([result.rays, stops, *r2, *cos])
    out[~result.valid] = np.nan
    return out


def exact_evaluator(lens: Lens, paths: list, jobs: np.ndarray, incidence: bool = False):
    """``evaluate(inputs (n_in, n), job) -> (n_out, n)`` for the native renderer."""
    rim_sets = [set(exact_outputs(lens, p)[1]) for p in paths]
    cosine_events = [reflection_events(lens, p) if incidence else () for p in paths]

    def evaluate(inputs: np.ndarray, job: int) -> np.ndarray:
        b = jobs[job]
        path_id = int(b["path_id"])
        path, rims, wl = paths[path_id], rim_sets[path_id], float(b["wavelength_nm"])
        rays = np.ascontiguousarray(inputs[:4].T)
        out = _rows(lens, rays, wl, path, rims, cosine_events[path_id])
        columns = [out]
        h = JACOBIAN_STEP_MM
        for v in (0, 1):  # d(x, y)_out / d(x or y)_in by central differences
            plus, minus = rays.copy(), rays.copy()
            plus[:, v] += h
            minus[:, v] -= h
            columns.append((_rows(lens, plus, wl, path, rims)[:, :2]
                            - _rows(lens, minus, wl, path, rims)[:, :2]) / (2 * h))
        d_x, d_y = columns[1], columns[2]
        jac = np.column_stack([d_x[:, 0], d_y[:, 0], d_x[:, 1], d_y[:, 1]])
        return np.ascontiguousarray(np.hstack([out, jac]).T)

    return evaluate
