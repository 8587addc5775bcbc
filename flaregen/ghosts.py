"""Ghost enumeration and intensity estimates.

Takes a lens and a number of bounces; returns the :class:`Ghost` s of the seed's
Gamma(n, r, i) (DiIorio 2015, section 3.1):

    Gamma(n, r, i) = {()}                                                   if r = 0
                   = U_{n > r1 > i} U_{0 <= r2 < r1} (r1, r2) x Gamma(n, r - 2, r2)  otherwise,

started at i = 0 and taken over the surfaces that reflect (those separating two different
media; an air-to-air stop reflects nothing). For the n reflecting surfaces, 2 bounces give
n (n - 1) / 2 ghosts.

The intensity estimate of a ghost is the product of the Fresnel reflectances at its bounces
and the transmittances at every other interface it crosses, at normal incidence, with each
surface's coating (bare if none), at one wavelength.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import OptionError
from .lens.glass import checked_wavelengths
from .lens.model import Lens
from .lens.thinfilm import normal_reflectance as reflectance
from .path import path_events, path_label, path_name, reflections_of, validate_reflections

__all__ = ["MAX_BOUNCES", "Ghost", "enumerate_ghosts", "path_transmission"]

MAX_BOUNCES = 6


@dataclass(frozen=True, order=True)
class Ghost:
    """A reflection path: ``reflections`` are surface indices in order, e.g. ``(2, 0)``."""

    reflections: tuple[int, ...]

    @property
    def bounces(self) -> int:
        return len(self.reflections)

    @property
    def name(self) -> str:
        """Identifier usable in C++ and file names, e.g. ``g2_0``."""
        return path_name(self)

    def __str__(self) -> str:
        return path_label(self)


def _gamma(surfaces: tuple[int, ...], r: int, i: int) -> list[tuple[int, ...]]:
    if r == 0:
        return [()]
    out = []
    for r1 in (s for s in surfaces if s > i):
        for r2 in (s for s in surfaces if s < r1):
            out.extend((r1, r2, *rest) for rest in _gamma(surfaces, r - 2, r2))
    return out


def enumerate_ghosts(lens: Lens, bounces: int = 2) -> list[Ghost]:
    """All ghosts of ``lens`` with ``bounces`` reflections (even, >= 2), in Gamma's order."""
    if not isinstance(bounces, int) or bounces not in range(2, MAX_BOUNCES + 1, 2):
        raise OptionError(f"bounces must be an even number from 2 to {MAX_BOUNCES}, got "
                          f"{bounces!r} (the number of ghosts grows combinatorially)")
    ghosts = [Ghost(validate_reflections(lens, refl))
              for refl in _gamma(lens.reflecting_surfaces, bounces, 0)]
    return ghosts


def path_transmission(lens: Lens, ghost, wavelength_nm=550.0, reflections: bool = True,
                      factors: dict | None = None):
    """Fraction of the light that follows the path at normal incidence (float or array).

    ``ghost`` is None (primary path: the product of transmittances), a reflection tuple or a
    :class:`Ghost`. ``reflections=False`` leaves the reflections' factors out (the refractions'
    transmission alone: the renderer takes the reflections at each ray's angle).
    ``factors``: a dict kept across calls for one lens and one ``wavelength_nm``, holding
    each event's factor once computed (the paths of a render share their refractions).
    """
    refl = reflections_of(ghost)
    wl = checked_wavelengths(wavelength_nm)
    total = np.ones_like(wl)
    for ev in path_events(lens, refl):
        if ev.medium_in == ev.medium_out:
            continue
        if ev.reflect and not reflections:
            continue
        factor = None if factors is None else factors.get(ev)
        if factor is None:
            r = reflectance(ev.medium_in.index(wl), ev.medium_out.index(wl),
                            lens.surfaces[ev.surface].coating, wl)
            factor = r if ev.reflect else 1.0 - r
            if factors is not None:
                factors[ev] = factor
        total = total * factor
    return float(total) if total.ndim == 0 else total
