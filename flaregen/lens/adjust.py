"""Lens adjustments a photographer makes: the f-number (stop size).

Takes a Lens; returns a new Lens (frozen dataclasses: nothing is changed in place).
:func:`with_fstop` scales the aperture stop so that the paraxial f-number EFL / (2 r_EP) is
the one asked for, and sets the entrance radius (the input domain) to the new paraxial
entrance pupil radius, so the polynomials are fitted over the light that really enters. A
lens without a stop (the seed's doublet) has its entrance disc scaled instead.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..errors import OptionError
from . import paraxial
from .model import Lens

__all__ = ["f_number", "with_fstop"]

DESIGN_WAVELENGTH_NM = 550.0


def _pupil(lens: Lens, stop_radius: float) -> float:
    curv = [s.curvature for s in lens.surfaces]
    thick = [s.thickness for s in lens.surfaces]
    return paraxial.entrance_pupil_radius(curv, thick, list(lens.indices(DESIGN_WAVELENGTH_NM)),
                                          lens.stop_index, stop_radius, lens.object_distance)


def f_number(lens: Lens) -> float:
    """EFL / (2 r), r the paraxial entrance pupil radius (the stop's image; the entrance
    radius when the lens has no stop)."""
    if lens.stop_index is None:
        return abs(lens.efl) / (2.0 * lens.entrance_radius)
    return abs(lens.efl) / (2.0 * _pupil(lens, lens.surfaces[lens.stop_index].semi_aperture))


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
    stopped = replace(lens, surfaces=tuple(surfaces))
    entrance = _pupil(stopped, radius)
    return replace(stopped, entrance_radius=min(entrance, lens.surfaces[0].semi_aperture))
