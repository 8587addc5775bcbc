"""Lens adjustments a photographer makes: the f-number (stop size) and the focus.

Takes a Lens; returns a new Lens (frozen dataclasses: nothing is changed in place).
:func:`with_fstop` scales the aperture stop so that the paraxial f-number EFL / (2 r_EP) is
the one asked for, and changes nothing else: the light still enters through the whole front
aperture (``Lens.domain_radius``) and the smaller stop clips it, as in a camera. A lens
without a stop (the seed's doublet) has its aperture at the entrance disc, which is scaled
instead.
:func:`with_focus` focuses on an object at a distance: the object plane moves there and the
sensor to the paraxial image of its axial point at 550 nm. :func:`with_aspect` gives the
sensor a plate's aspect.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..errors import OptionError
from . import paraxial
from .model import Lens, Sensor

__all__ = ["adjusted", "f_number", "kernel_lens", "pupil_radius", "with_aspect", "with_focus",
           "with_fstop"]

DESIGN_WAVELENGTH_NM = 550.0


def _pupil(lens: Lens, stop_radius: float) -> float:
    curv = [s.curvature for s in lens.surfaces]
    thick = [s.thickness for s in lens.surfaces]
    return paraxial.entrance_pupil_radius(curv, thick, list(lens.indices(DESIGN_WAVELENGTH_NM)),
                                          lens.stop_index, stop_radius, lens.object_distance)


def pupil_radius(lens: Lens) -> float:
    """The paraxial entrance pupil radius (the stop's image; the entrance radius when the
    lens has no stop)."""
    if lens.stop_index is None:
        return lens.entrance_radius
    return _pupil(lens, lens.surfaces[lens.stop_index].semi_aperture)


def f_number(lens: Lens) -> float:
    """EFL / (2 r), r the paraxial entrance pupil radius (:func:`pupil_radius`)."""
    return abs(lens.efl) / (2.0 * pupil_radius(lens))


def with_fstop(lens: Lens, fstop: float) -> Lens:
    """``lens`` stopped to ``fstop`` (only smaller apertures than its own are possible)."""
    if not (isinstance(fstop, int | float) and math.isfinite(fstop) and fstop > 0):
        raise OptionError(f"f-number must be a positive number, got {fstop!r}")
    stop = lens.stop_index
    own = f_number(lens)
    if fstop < own * (1 - 1e-9):
        raise OptionError(f"f/{fstop:g} is faster than the lens's own f/{own:.3g}; accepted: "
                          f"f-numbers >= {own:.3g}")
    if stop is None:  # the entrance disc is the aperture
        return replace(lens, entrance_radius=lens.entrance_radius * own / fstop)
    radius = lens.surfaces[stop].semi_aperture * own / fstop
    surfaces = list(lens.surfaces)
    surfaces[stop] = replace(surfaces[stop], semi_aperture=radius)
    return replace(lens, surfaces=tuple(surfaces))


def with_focus(lens: Lens, distance_mm: float) -> Lens:
    """``lens`` focused on an object ``distance_mm`` in front of its first vertex (inf:
    infinity): the sensor moves to the object's paraxial image at 550 nm."""
    if not (isinstance(distance_mm, int | float) and distance_mm > 0):
        raise OptionError(f"focus distance must be a positive number of mm or inf, got "
                          f"{distance_mm!r}")
    curv = [s.curvature for s in lens.surfaces]
    thick = [s.thickness for s in lens.surfaces]
    image = paraxial.image_distance(curv, thick, list(lens.indices(DESIGN_WAVELENGTH_NM)),
                                    float(distance_mm))
    if not (math.isfinite(image) and image > 0):
        raise OptionError(f"an object at {distance_mm:g} mm has no real image behind the lens "
                          f"(paraxial image at {image:.4g} mm); focus farther away")
    return replace(lens, object_distance=float(distance_mm),
                   sensor_z=float(sum(thick[:-1]) + image))


def kernel_lens(lens: Lens, focus: float | None = None) -> Lens:
    """The lens a render's kernels are built for: focused at ``focus`` mm, at its own full
    aperture. Stopping down changes only the stop, and the renderer clips the kernels' stop
    outputs with the stop it renders, so one kernel set serves every f-number."""
    return adjusted(lens, None, focus)


def with_aspect(lens: Lens, width_px: int, height_px: int) -> Lens:
    """``lens`` with a sensor of the same width (mm and pixels) and the aspect ``width_px`` :
    ``height_px`` (a plate's); where its half-diagonal grows, the field angle grows with it
    (tan(field) in proportion), so the taller frame's corners stay in the input domain."""
    s = lens.sensor
    if width_px * s.height_px == height_px * s.width_px:
        return lens
    rows = max(1, round(s.width_px * height_px / width_px))
    sensor = Sensor(s.width_mm, s.width_px, rows)
    field = lens.field_angle_deg
    if sensor.half_diagonal_mm > s.half_diagonal_mm:
        tangent = math.tan(math.radians(field)) * sensor.half_diagonal_mm / s.half_diagonal_mm
        field = math.degrees(math.atan(tangent))
    return replace(lens, sensor=sensor, field_angle_deg=field)


def adjusted(lens: Lens, fstop: float | None = None, focus: float | None = None) -> Lens:
    """``lens`` stopped to ``fstop`` and focused at ``focus`` mm (None: as it is)."""
    if focus is not None:
        lens = with_focus(lens, focus)
    if fstop is not None:
        lens = with_fstop(lens, fstop)
    return lens
