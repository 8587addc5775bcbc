"""Which surface rims vignette a path: where a polynomial render must clip besides the stop.

Takes a lens, a path and a wavelength; returns indices of the path's events (other than its
meetings with the aperture stop, which every system outputs) whose rims clip the rays that
would otherwise pass the stop and land on the sensor, found by an exact trace of domain rays
that clips at the stop only (:func:`flaregen.domain.landing_samples` with ``rims=False``).
Rims clip overlapping sets of rays, so the events are chosen greedily (the rim that clips
most of the rays not yet clipped, then the next) until what is left unclipped is below
``min_fraction`` of the landing rays. The renderer asks the polynomial systems for the squared
hit radius at those events (``rim{e}_r2``) and clips there, as the exact tracer does at
every rim.
"""

from __future__ import annotations

import functools

import numpy as np

from .domain import landing_samples
from .lens.model import Lens
from .path import path_events, reflections_of

__all__ = ["clipping_events"]

MAX_DRAWS = 100_000  # rays traced per path at most: a path that lands so rarely is faint


def clipping_events(lens: Lens, ghost, wavelength_nm: float = 550.0, samples: int = 8000,
                    min_fraction: float = 1e-3, count: int = 0) -> tuple[int, ...]:
    """The rims (event indices, in path order) that together clip all but ``min_fraction`` of
    ``samples`` rays that pass the stop and land on the sensor when no rim clips (fixed
    seed, drawn over the whole domain by :func:`flaregen.domain.landing_samples`); with
    ``count``, at least that many where the path has them: then the rims those rays come
    closest to (largest hit radius over semi-aperture) follow the ones that clip. Clipping
    at a rim no ray crosses changes nothing, and kernels with as many rims share a unit."""
    chosen, closeness = _clipping_events(lens, reflections_of(ghost), float(wavelength_nm),
                                         int(samples), float(min_fraction))
    extra = [e for e in closeness if e not in chosen][:max(0, count - len(chosen))]
    return tuple(sorted((*chosen, *extra)))


@functools.lru_cache(maxsize=256)
def _clipping_events(lens, refl, wavelength_nm, samples, min_fraction):
    """The greedy clipping rims and every rim event, closest first."""
    events = path_events(lens, refl)
    rims = [k for k, ev in enumerate(events) if ev.surface != lens.stop_index]
    data = landing_samples(lens, refl, wavelength_nm, samples, seed=17, max_draws=MAX_DRAWS,
                           rims=False)
    if not data.count:
        return (), tuple(rims)
    clips, reach = {}, {}
    for k in rims:
        radius = lens.surfaces[events[k].surface].semi_aperture
        r2 = data.hits[:, k, 0] ** 2 + data.hits[:, k, 1] ** 2
        reach[k] = float(r2.max()) / radius**2
        outside = r2 > radius**2
        if outside.any():
            clips[k] = outside
    remaining = np.any(list(clips.values()), axis=0) if clips else np.zeros(0, bool)
    chosen: list[int] = []
    limit = min_fraction * data.count
    while remaining.sum() > limit:
        best = max(clips, key=lambda k: int((clips[k] & remaining).sum()))
        chosen.append(best)
        remaining &= ~clips.pop(best)
    return tuple(sorted(chosen)), tuple(sorted(rims, key=lambda k: (-reach[k], k)))
