"""The exact tracer as a render evaluator: the lens and paths the native tracer runs.

``--exact`` renders trace every ray through the lens in the renderer's core
(``cpp_runtime/fg_exact.hpp``, on every thread) instead of calling kernels. Its outputs follow
:func:`flaregen.outputs.render_outputs`: the sensor ray, every stop crossing, the squared hit
radius at every other event of the path (so the renderer clips at every rim, as the tracer
does), the incidence cosine at each reflection when asked, and the Jacobian (exact
derivatives by the entrance position). Rays that miss a surface or are totally internally
reflected give NaN rows. :func:`exact_spec` describes the lens and each job's path as the
core reads them.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..lens.model import Lens
from ..outputs import OutputSpec, Role, render_outputs
from ..path import path_events, reflection_events
from ..vignetting import clipping_events
from .plan import MAX_RIMS

__all__ = ["exact_outputs", "exact_spec"]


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


def _path_rows(lens: Lens, path, wavelength_nm: float, incidence: bool) -> tuple[list, list]:
    """The events of ``path`` as the core's rows (surface, reflect, stop, rim and cosine
    columns) and their n_in / n_out at ``wavelength_nm``."""
    outputs, _ = exact_outputs(lens, path, incidence)
    column = {(o.role, o.index): i for i, o in enumerate(outputs)}
    rows, eta, crossings = [], [], 0
    for e, ev in enumerate(path_events(lens, path)):
        stop_col = -1
        if ev.surface == lens.stop_index:
            stop_col = column[(Role.STOP_X, crossings)]
            crossings += 1
        rows.append([ev.surface, int(ev.reflect), stop_col,
                     column.get((Role.RIM_R2, e), -1), column.get((Role.COS_I, e), -1)])
        eta.append(1.0 if ev.reflect else float(ev.medium_in.index(wavelength_nm)
                                                / ev.medium_out.index(wavelength_nm)))
    return rows, eta


def exact_spec(lens: Lens, paths: list, jobs: np.ndarray, incidence: bool = False) -> dict:
    """The lens and every job's path for the native exact tracer (see
    ``cpp_runtime/render.hpp:read_exact``)."""
    rows: list = []
    eta: list = []
    offsets = [0]
    cache: dict = {}
    for b in jobs:
        key = (int(b["path_id"]), float(b["wavelength_nm"]))
        if key not in cache:
            cache[key] = _path_rows(lens, paths[key[0]], key[1], incidence)
        rows += cache[key][0]
        eta += cache[key][1]
        offsets.append(len(rows))
    surfaces = np.array([[s.curvature, z] for s, z in zip(lens.surfaces, lens.vertex_z,
                                                          strict=True)], dtype=np.float64)
    return {"surfaces": surfaces, "sensor_z": float(lens.sensor_z),
            "offsets": np.array(offsets, dtype=np.int32),
            "events": np.array(rows, dtype=np.int32).reshape(-1, 5),
            "eta": np.array(eta, dtype=np.float64)}
