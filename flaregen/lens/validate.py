"""Physical checks of a lens prescription: can this lens exist, and are its figures sane?

Takes the parsed surfaces (:func:`check_surfaces`) or a built lens (:func:`check_lens`) and
the source name used in messages; returns them unchanged when they are physically possible.
In strict mode (the default) a problem raises :class:`~flaregen.errors.LensSpecError` (or
``GlassError`` for a medium) whose message names the surface, as in
``surfaces[3] (surface 4)``, the bad number and what is accepted. In lenient mode the small
inconsistencies of real lens databases are clamped instead, with a :class:`LensWarning` that
names the surface and the old and new values:

- a semi-aperture larger than ``|radius|`` becomes ``|radius|`` (done by the spec reader);
- a negative edge thickness between consecutive surfaces: the semi-apertures shrink until the
  edge thickness is zero, by at most :data:`LENIENT_MAX_SHRINK` of each semi-aperture.

The checks (every threshold is a module constant):

- edges: each surface is its spherical cap out to its semi-aperture, continued by a flat land
  at the rim's sag. Consecutive profiles must not cross. Between two spheres the gap
  ``t + sag2(h) - sag1(h)`` is monotonic in h (the slope of a sag grows with the curvature), so
  checking it at h = 0 (the thickness) and at both semi-apertures covers every height.
- a glass (any non-air medium) between two surfaces needs a centre thickness > 0.
- dispersion: every medium's index over :data:`DISPERSION_RANGE_NM` is finite and within
  :data:`INDEX_RANGE`.
- derived figures: the EFL not NaN; the sensor plane finite and behind both the last vertex
  and the rim of the last surface; the entrance radius finite and > 0; the field angle finite,
  at least :data:`MIN_FIELD_DEG` and below :data:`MAX_FIELD_DEG` (below 60 deg when the file
  gives ``field_angle``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence

import numpy as np

from ..errors import GlassError, LensSpecError
from .glass import show_value
from .model import Lens, Surface

__all__ = ["DISPERSION_RANGE_NM", "INDEX_RANGE", "LENIENT_MAX_SHRINK", "MAX_FIELD_DEG",
           "MIN_FIELD_DEG", "LensWarning", "check_lens", "check_surfaces", "edge_gap", "sag",
           "surface_label"]

DISPERSION_RANGE_NM = (440.0, 660.0)
INDEX_RANGE = (1.0, 3.0)
MAX_FIELD_DEG = 85.0
MIN_FIELD_DEG = 1e-3
LENIENT_MAX_SHRINK = 0.25
EDGE_TOLERANCE = 1e-9       # mm per mm of the larger semi-aperture (rounding only)
_DISPERSION_SAMPLES = 23


class LensWarning(UserWarning):
    """A lens input that lenient mode changed (the message gives the old and new values)."""


def surface_label(i: int) -> str:
    """``surfaces[i] (surface i+1)``: the 0-based index of the file and the 1-based number."""
    return f"surfaces[{i}] (surface {i + 1})"


def sag(radius: float, h: float) -> float:
    """z of a sphere of signed ``radius`` at height ``h`` from its vertex (0 for flat).

    Equals R - sign(R) sqrt(R^2 - h^2), in a form that neither overflows nor cancels; h is
    clipped to |R|.
    """
    if math.isinf(radius):
        return 0.0
    u = min(h / abs(radius), 1.0)
    return math.copysign(h * u / (1.0 + math.sqrt(1.0 - u * u)), radius)


def _profile(surface: Surface, h: float) -> float:
    """Sag of a surface at height h: its cap out to the semi-aperture, then a flat land."""
    return sag(surface.radius, min(h, surface.semi_aperture))


def edge_gap(front: Surface, back: Surface, h: float) -> float:
    """Axial distance from ``front`` to the next surface ``back`` at height ``h`` (mm)."""
    return front.thickness + _profile(back, h) - _profile(front, h)


def _root(front: Surface, back: Surface, lo: float, hi: float) -> float:
    """Largest height in [lo, hi] found by bisection with a gap >= 0 (gap(lo) >= 0 > gap(hi))."""
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if edge_gap(front, back, mid) >= 0.0:
            lo = mid
        else:
            hi = mid
    return lo


def _overlap_error(source: str, i: int, front: Surface, back: Surface, h: float,
                   gap: float) -> LensSpecError:
    return LensSpecError(
        f"{source}: {surface_label(i)} and {surface_label(i + 1)}: the surfaces overlap: at "
        f"height {h:.6g} mm the edge thickness is {gap:.6g} mm (centre thickness "
        f"{front.thickness:g} mm, sags {_profile(front, h):.6g} and {_profile(back, h):.6g} mm"
        f", semi-apertures {front.semi_aperture:g} and {back.semi_aperture:g} mm); it must be "
        ">= 0: reduce a semi-aperture or increase the thickness")


def _shrink(surfaces: list[Surface], k: int, new_sa: float, source: str, why: str,
            original: float) -> None:
    """Lenient: reduce surface k's semi-aperture to ``new_sa``, with a warning; refused below
    (1 - LENIENT_MAX_SHRINK) times the ``original`` one."""
    old = surfaces[k].semi_aperture
    if new_sa >= old:
        return
    if new_sa < (1.0 - LENIENT_MAX_SHRINK) * original:
        raise LensSpecError(
            f"{source}: {surface_label(k)} field 'semi_aperture': {why}; fixing it needs a "
            f"semi-aperture of {new_sa:.6g} mm instead of {original:g} mm, more than lenient "
            "mode's "
            f"{LENIENT_MAX_SHRINK:.0%} reduction: fix the prescription")
    warnings.warn(f"{source}: {surface_label(k)} field 'semi_aperture': {why}; lenient mode "
                  f"reduced it from {old:g} to {new_sa:.6g} mm", LensWarning, stacklevel=2)
    surfaces[k] = dataclasses.replace(surfaces[k], semi_aperture=new_sa)


def _check_pair(surfaces: list[Surface], i: int, source: str,
                originals: Sequence[float] | None) -> bool:
    """Check surfaces i and i + 1 at both semi-apertures. Lenient mode (``originals``, the
    semi-apertures as given) shrinks them instead of failing. True if one changed."""
    front, back = surfaces[i], surfaces[i + 1]
    h_min = min(front.semi_aperture, back.semi_aperture)
    h_max = max(front.semi_aperture, back.semi_aperture)
    tolerance = EDGE_TOLERANCE * max(h_max, 1.0)
    for lo, h in ((0.0, h_min), (h_min, h_max)):
        gap = edge_gap(front, back, h)
        if gap >= -tolerance:
            continue
        if originals is None:
            raise _overlap_error(source, i, front, back, h, gap)
        why = (f"the edge thickness between {surface_label(i)} and {surface_label(i + 1)} "
               f"is {gap:.4g} mm at height {h:.6g} mm")
        new_sa = _root(front, back, lo, h)
        for k in (i, i + 1):
            if surfaces[k].semi_aperture == h:
                _shrink(surfaces, k, new_sa, source, why, originals[k])
        return True
    return False


def _check_edges(surfaces: list[Surface], source: str, lenient: bool) -> None:
    """No two consecutive surface profiles cross; lenient mode shrinks until none do."""
    originals = [s.semi_aperture for s in surfaces] if lenient else None
    for _ in range(2 * len(surfaces) + 2):
        changed = False
        for i in range(len(surfaces) - 1):
            changed |= _check_pair(surfaces, i, source, originals)
        if not changed:
            return
    for i in range(len(surfaces) - 1):
        _check_pair(surfaces, i, source, None)


def _check_glass_thickness(surfaces: Sequence[Surface], source: str) -> None:
    """A glass between two surfaces needs a centre thickness > 0."""
    for i, s in enumerate(surfaces[:-1]):
        if not s.medium.is_air and s.thickness <= 0.0:
            raise LensSpecError(
                f"{source}: {surface_label(i)} field 'thickness': the glass "
                f"{show_value(s.medium.name)} after this surface has centre thickness "
                f"{s.thickness:g} mm; a glass element needs a thickness > 0 mm")


def _check_dispersion(surfaces: Sequence[Surface], source: str) -> None:
    """Every medium's index over DISPERSION_RANGE_NM is finite and within INDEX_RANGE."""
    wavelengths = np.linspace(*DISPERSION_RANGE_NM, _DISPERSION_SAMPLES)
    lo, hi = INDEX_RANGE
    for i, s in enumerate(surfaces):
        with np.errstate(all="ignore"):
            n = np.broadcast_to(np.asarray(s.medium.index(wavelengths), dtype=float),
                                wavelengths.shape)
        bad = ~(np.isfinite(n) & (n >= lo - 1e-12) & (n <= hi))
        if bad.any():
            k = int(np.argmax(bad))
            raise GlassError(
                f"{source}: {surface_label(i)} field 'medium': {show_value(s.medium.name)} has "
                f"index {n[k]:.6g} at {wavelengths[k]:g} nm; accepted: a finite index within "
                f"{lo:g}-{hi:g} over {DISPERSION_RANGE_NM[0]:g}-{DISPERSION_RANGE_NM[1]:g} nm")


def check_surfaces(surfaces: Sequence[Surface], source: str = "<dict>", *,
                   lenient: bool = False) -> tuple[Surface, ...]:
    """Check glass thicknesses, dispersion and that no surfaces overlap.

    Returns the surfaces; in lenient mode with semi-apertures reduced (and warned about) where
    an edge thickness was negative. Raises LensSpecError or GlassError otherwise.
    """
    out = list(surfaces)
    _check_glass_thickness(out, source)
    _check_dispersion(out, source)
    _check_edges(out, source, lenient)
    return tuple(out)


def _finite_positive(value: float, what: str, source: str, produced_by: str) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise LensSpecError(f"{source}: the {what} is {value:.6g}; it must be a finite number "
                            f"> 0; it was derived from {produced_by}")


def check_lens(lens: Lens, source: str | None = None, *,
               field_derived: bool = True) -> Lens:
    """Check the derived figures of a built lens: EFL, sensor plane, entrance radius, field.

    ``field_derived`` says whether the field angle came from the sensor and the EFL (then it
    must stay below MAX_FIELD_DEG) or from the file's ``field_angle``. Returns ``lens``.
    """
    source = lens.source if source is None else source
    if math.isnan(lens.efl):
        raise LensSpecError(f"{source}: the effective focal length is not a number; check the "
                            "magnitudes of the radii and thicknesses")
    last = lens.surfaces[-1]
    last_z = lens.vertex_z[-1]
    rim_z = last_z + max(0.0, _profile(last, last.semi_aperture))
    if not (math.isfinite(lens.sensor_z) and lens.sensor_z > rim_z):
        raise LensSpecError(
            f"{source}: sensor: the sensor plane z = {lens.sensor_z:.6g} mm must be finite and "
            f"behind the last vertex (z = {last_z:.6g} mm) and the rim of its surface "
            f"(z = {rim_z:.6g} mm); it was derived from the thicknesses and sensor.distance "
            "(or the paraxial focus)")
    _finite_positive(lens.entrance_radius, "entrance radius (mm)", source,
                     "entrance_radius, or the stop and first semi-apertures")
    field = lens.field_angle_deg
    limit = MAX_FIELD_DEG if field_derived else 60.0
    if not (math.isfinite(field) and MIN_FIELD_DEG <= field < limit):
        origin = (f"derived from the sensor half-diagonal {lens.sensor.half_diagonal_mm:.6g} "
                  f"mm and the EFL {lens.efl:.6g} mm; give field_angle in deg, another "
                  "sensor.width or check the radii and thicknesses" if field_derived
                  else "given by field_angle")
        raise LensSpecError(f"{source}: field 'field_angle': the field angle is {field:.6g} "
                            f"deg; accepted: {MIN_FIELD_DEG:g} <= field < {limit:g} deg; it "
                            f"was {origin}")
    return lens
