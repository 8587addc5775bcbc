"""Ghost ray-transfer systems: the Taylor polynomial of a light path, to any degree.

Takes a lens, a path (a ghost or ``None`` for the primary path), a degree and a wavelength;
returns the :class:`~flaregen.poly.system.PolySystem` that maps a ray ``(x, y, dx, dy)`` on the
entrance plane z = 0 to the sensor plane. It runs the exact ray equations of
:mod:`flaregen.raymath` (the tracer's) on truncated power series about the axial ray
(differential algebra), so the result is the exact Taylor polynomial of the traced path: no
hand-derived element expansions and none of their sign traps.

Outputs: ``x, y, dx, dy`` on the sensor plane, then ``stop{k}_x, stop{k}_y`` for the k-th time
the path meets the aperture stop (k = 0, 1, ... in path order; none when the lens has no stop),
then ``rim{e}_r2``, the squared radius of the hit point at event e of the path, for the events
asked for in ``rims`` (the renderer asks for the rims that vignette the path, see
:mod:`flaregen.vignetting`), then ``cos{e}``, the cosine of the angle of incidence at event e
(its absolute value: the ray's direction against the surface normal), for the events asked
for in ``incidence`` (the renderer asks for a ghost's reflections).

With ``wavelength_nm=None`` the wavelength is a fifth input ``lambda`` in nanometres; the
polynomial variable is u = (lambda - 550) / 110, so 440-660 nm maps onto [-1, 1] (the system's
``input_offset`` / ``input_scale`` record this and kernels apply it in their prologue).
"""

from __future__ import annotations

import functools

import numpy as np

from .. import raymath
from ..errors import OptionError
from ..lens.glass import checked_wavelengths
from ..lens.model import Lens
from ..outputs import render_outputs
from ..path import path_events, reflections_of
from .algebra import TPS, variables
from .system import PolySystem, SystemInfo

__all__ = ["MAX_DEGREE", "WAVELENGTH_CENTRE_NM", "WAVELENGTH_SCALE_NM", "ghost_system",
           "ghost_systems"]

WAVELENGTH_CENTRE_NM = 550.0
WAVELENGTH_SCALE_NM = 110.0
MAX_DEGREE = 15


def ghost_system(lens: Lens, ghost=None, degree: int = 3,
                 wavelength_nm: float | None = 550.0, rims=(), incidence=()) -> PolySystem:
    """Taylor polynomial system of the primary path (``ghost=None``) or a ghost.

    Args:
        lens: the lens.
        ghost: None, a reflection tuple such as ``(2, 0)``, or a :class:`~flaregen.Ghost`.
        degree: total degree of the truncation (1 to 15).
        wavelength_nm: the wavelength, or None to make it the fifth input ``lambda``.
        rims: indices of path events whose squared hit radius to output as ``rim{e}_r2``.
        incidence: indices of path events whose incidence cosine to output as ``cos{e}``.
    """
    if wavelength_nm is None:
        return _systems(lens, ghost, degree, None, rims, incidence)[0]
    return ghost_systems(lens, ghost, degree, [wavelength_nm], rims, incidence)[0]


def ghost_systems(lens: Lens, ghost, degree: int, wavelengths_nm,
                  rims=(), incidence=()) -> tuple[PolySystem, ...]:
    """:func:`ghost_system` at each of ``wavelengths_nm``, derived in one pass: the series
    carry one coefficient row per wavelength (a batched truncated power series), so a path
    costs about as much at twelve wavelengths as at one. The results equal separate
    derivations to rounding."""
    wls = tuple(float(w) for w in np.atleast_1d(checked_wavelengths(wavelengths_nm)))
    if not wls:
        raise OptionError("ghost_systems needs at least one wavelength")
    return _systems(lens, ghost, degree, wls, rims, incidence)


def _event_indices(name: str, values, n_events: int) -> tuple[int, ...]:
    indices = tuple(sorted({int(e) for e in values}))
    if any(not 0 <= e < n_events for e in indices):
        raise OptionError(f"{name} events {indices} outside the path's 0..{n_events - 1}")
    return indices


def _systems(lens, ghost, degree, wls, rims, incidence) -> tuple[PolySystem, ...]:
    if not isinstance(degree, int | np.integer) or not 1 <= degree <= MAX_DEGREE:
        raise OptionError(f"degree must be an integer in 1..{MAX_DEGREE}, got {degree!r}")
    n_events = len(path_events(lens, ghost))
    return _ghost_systems(lens, reflections_of(ghost), int(degree), wls,
                          _event_indices("rim", rims, n_events),
                          _event_indices("incidence", incidence, n_events))


@functools.lru_cache(maxsize=512)
def _ghost_systems(lens: Lens, refl, degree: int, wavelengths: tuple[float, ...] | None,
                   rims: tuple[int, ...], incidence: tuple[int, ...]) -> tuple[PolySystem, ...]:
    events = path_events(lens, refl)
    spectral = wavelengths is None
    x, y, dx, dy, *extra = variables(5 if spectral else 4, degree)
    if spectral:
        lam_um = (extra[0] * WAVELENGTH_SCALE_NM + WAVELENGTH_CENTRE_NM) * 1e-3
        indices = {}

        def index(medium):
            if medium not in indices:
                indices[medium] = medium.index_um(lam_um)
            return indices[medium]
    else:
        wl = np.array(wavelengths)

        def index(medium):
            values = np.asarray(medium.index(wl), dtype=float)
            return values if len(wl) > 1 else float(values.reshape(-1)[0])

    dz = raymath.sqrt(1.0 - dx * dx - dy * dy)
    px, py, pz = x, y, 0.0
    stop_hits: list[TPS] = []
    rim_hits: list[TPS] = []
    cosines: list[TPS] = []
    for k, ev in enumerate(events):
        c = lens.surfaces[ev.surface].curvature
        s = float(ev.direction)
        qx, qy, qz = px, py, pz - lens.vertex_z[ev.surface]
        t, _ = raymath.intersect(qx, qy, qz, dx, dy, dz, c, s)
        qx, qy, qz = qx + t * dx, qy + t * dy, qz + t * dz
        px, py, pz = qx, qy, qz + lens.vertex_z[ev.surface]
        if ev.surface == lens.stop_index:
            stop_hits.extend((qx, qy))
        if k in rims:
            rim_hits.append(qx * qx + qy * qy)
        nx, ny, nz = raymath.normal(qx, qy, qz, c)
        cos_i = -(nx * dx + ny * dy + nz * dz)
        if k in incidence:  # the normal faces the incoming ray when s cos_i > 0
            cosines.append(s * cos_i)
        if ev.reflect:
            dx, dy, dz = raymath.reflect(dx, dy, dz, nx, ny, nz, cos_i)
        else:
            eta = index(ev.medium_in) / index(ev.medium_out)
            (dx, dy, dz), _ = raymath.refract(dx, dy, dz, s * nx, s * ny, s * nz, s * cos_i,
                                              eta)
    t = (lens.sensor_z - pz) / dz
    outputs = [px + t * dx, py + t * dy, dx, dy, *stop_hits, *rim_hits, *cosines]
    specs = render_outputs(len(stop_hits) // 2, rims, incidence=incidence)
    names = tuple(o.name for o in specs)
    b = outputs[0].basis
    inputs = ("x", "y", "dx", "dy", "lambda") if spectral else ("x", "y", "dx", "dy")
    offset = (0.0, 0.0, 0.0, 0.0, WAVELENGTH_CENTRE_NM) if spectral else ()
    scale = (1.0, 1.0, 1.0, 1.0, WAVELENGTH_SCALE_NM) if spectral else ()
    members = [None] if spectral else list(wavelengths)
    rows = [np.broadcast_to(o.coeffs, (len(members), b.size)) for o in outputs]
    systems = []
    for m, wavelength in enumerate(members):
        info = SystemInfo(lens=lens, ghost=refl, wavelength_nm=wavelength, taylor_degree=degree)
        systems.append(PolySystem(inputs, names, tuple(b.exponents for _ in outputs),
                                  tuple(r[m] for r in rows), offset, scale, info, specs))
    return tuple(systems)
