"""Exact vectorised ray tracer: the ground truth every polynomial is measured against.

Takes a lens, rays ``(N, 4)`` float64 ``(x, y, dx, dy)`` on the plane z = 0 tangent to the first
vertex (travelling +z, ``(dx, dy)`` the x and y components of the unit direction), a wavelength
and a path (``ghost=None`` for the primary path); returns a :class:`TraceResult` with the rays
on the sensor plane, a validity mask and, per ray, why it failed.

Surfaces are spheres (or planes) through their vertex: with q the point relative to the vertex
and c = 1/R, the surface is c |q|^2 - 2 q_z = 0 and its unit normal is (c q_x, c q_y, c q_z - 1).
The intersection takes the root continuous with the flat case, t = -C / (B - s sqrt(B^2 - c C))
(B = c q.d - d_z, C = c |q|^2 - 2 q_z, s = sign d_z), which is stable for any curvature.
Refraction is the vector form of Snell's law, reflection the mirror law. A ray that misses a
sphere, falls outside a semi-aperture or the stop, is totally internally reflected, or has
|(dx, dy)| >= 1 is marked invalid (its output row is NaN) with a status code.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from . import raymath
from .errors import InputError
from .lens.glass import checked_wavelengths
from .lens.model import Lens
from .path import Event, path_events

__all__ = ["TRACE_COUNTS", "Status", "TraceResult", "trace"]

# Calls of :func:`trace` and rays traced in this process (instrumentation: tests and
# benchmarks count the tracing that a cached or shared step avoids).
TRACE_COUNTS = {"calls": 0, "rays": 0}


class Status(IntEnum):
    """Why a ray is invalid (``OK`` for a valid ray)."""

    OK = 0
    BAD_INPUT = 1
    MISSED = 2
    CLIPPED = 3
    STOPPED = 4
    TIR = 5
    BACKWARDS = 6


@dataclass(frozen=True)
class TraceResult:
    """Rays on the sensor plane.

    Attributes:
        rays: ``(N, 4)`` ``(x, y, dx, dy)`` on the sensor plane; NaN rows where invalid.
        valid: ``(N,)`` bool.
        status: ``(N,)`` :class:`Status` codes (``failed_at`` gives the event index).
        failed_at: ``(N,)`` index of the event where the ray failed, -1 if it did not.
        stop_points: ``(N, k, 2)`` ``(x, y)`` at each of the k meetings with the stop surface
            (k = 0 when the lens has no stop).
        hits: if requested, ``(N, 3)`` hit points per event (in path order), else None.
        cosines: with ``hits``, ``(N,)`` per event: the cosine of the angle of incidence
            there, |d . n| (in [0, 1]), else None.
        events: the path's events.
    """

    def __repr__(self) -> str:
        n = len(self.valid)
        return f"TraceResult({n} rays, {int(self.valid.sum())} valid, {len(self.events)} events)"

    rays: np.ndarray
    valid: np.ndarray
    status: np.ndarray
    failed_at: np.ndarray
    stop_points: np.ndarray
    hits: tuple[np.ndarray, ...] | None
    events: tuple[Event, ...]
    cosines: tuple[np.ndarray, ...] | None = None

    @property
    def directions(self) -> np.ndarray:
        """Unit direction vectors ``(N, 3)`` on the sensor plane."""
        d = self.rays[:, 2:4]
        return np.column_stack([d, np.sqrt(1.0 - (d * d).sum(axis=1))])


def _as_rays(rays) -> np.ndarray:
    arr = np.asarray(rays, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 4:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputError(f"rays must have shape (N, 4) as (x, y, dx, dy); got {arr.shape}")
    return arr


def trace(lens: Lens, rays, wavelength_nm=550.0, ghost=None, *, clip: bool = True,
          return_hits: bool = False) -> TraceResult:
    """Trace rays exactly through the primary path or a ghost to the sensor plane.

    Args:
        lens: the lens.
        rays: ``(N, 4)`` ``(x, y, dx, dy)`` on z = 0.
        wavelength_nm: a wavelength, or an ``(N,)`` array of one per ray.
        ghost: None (primary path), a reflection tuple such as ``(2, 0)``, or a ``Ghost``.
        clip: mark rays outside a semi-aperture or the stop invalid (default True).
        return_hits: also return every hit point and incidence cosine.
    """
    arr = _as_rays(rays)
    TRACE_COUNTS["calls"] += 1
    TRACE_COUNTS["rays"] += arr.shape[0]
    events = path_events(lens, ghost)
    wl = checked_wavelengths(wavelength_nm)
    n_rays = arr.shape[0]
    status = np.zeros(n_rays, dtype=np.int8)
    failed_at = np.full(n_rays, -1, dtype=np.int16)

    def fail(mask, code, at):
        new = mask & (status == Status.OK)
        status[new] = code
        failed_at[new] = at

    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        px, py = arr[:, 0].copy(), arr[:, 1].copy()
        pz = np.zeros(n_rays)
        dx, dy = arr[:, 2].copy(), arr[:, 3].copy()
        s2 = dx * dx + dy * dy
        fail(~(s2 < 1.0) | ~np.isfinite(arr).all(axis=1), Status.BAD_INPUT, -1)
        dz = np.sqrt(1.0 - s2)
        index_cache: dict = {}

        def index_of(medium):
            if medium not in index_cache:
                index_cache[medium] = medium.index(wl)
            return index_cache[medium]

        stop = lens.stop_index
        stop_points, hits, cosines = [], [], []
        for k, ev in enumerate(events):
            surf = lens.surfaces[ev.surface]
            c = surf.curvature
            qx, qy, qz = px, py, pz - lens.vertex_z[ev.surface]
            t, disc = raymath.intersect(qx, qy, qz, dx, dy, dz, c, np.sign(dz))
            fail(~(disc >= 0.0) | ~np.isfinite(t), Status.MISSED, k)
            qx, qy, qz = qx + t * dx, qy + t * dy, qz + t * dz
            px, py, pz = qx, qy, qz + lens.vertex_z[ev.surface]
            if clip:
                outside = qx * qx + qy * qy > surf.semi_aperture**2
                fail(outside, Status.STOPPED if ev.surface == stop else Status.CLIPPED, k)
            if ev.surface == stop:
                stop_points.append(np.column_stack([qx, qy]))
            if return_hits:
                hits.append(np.column_stack([px, py, pz]))
            nx, ny, nz = raymath.normal(qx, qy, qz, c)
            cos_i = -(nx * dx + ny * dy + nz * dz)
            if return_hits:
                cosines.append(np.abs(cos_i))
            if ev.reflect:
                dx, dy, dz = raymath.reflect(dx, dy, dz, nx, ny, nz, cos_i)
                continue
            flip = np.where(cos_i < 0.0, -1.0, 1.0)
            eta = index_of(ev.medium_in) / index_of(ev.medium_out)
            (dx, dy, dz), kk = raymath.refract(dx, dy, dz, nx * flip, ny * flip, nz * flip,
                                               cos_i * flip, eta)
            fail(kk < 0.0, Status.TIR, k)
        fail(~(dz > 0.0), Status.BACKWARDS, len(events))
        t = (lens.sensor_z - pz) / dz
        out = np.column_stack([px + t * dx, py + t * dy, dx, dy])
        fail(~np.isfinite(out).all(axis=1), Status.MISSED, len(events))
    valid = status == Status.OK
    out[~valid] = np.nan
    stops = np.stack(stop_points, axis=1) if stop_points else np.zeros((n_rays, 0, 2))
    return TraceResult(rays=out, valid=valid, status=status, failed_at=failed_at,
                       stop_points=stops, hits=tuple(hits) if return_hits else None,
                       events=events, cosines=tuple(cosines) if return_hits else None)
