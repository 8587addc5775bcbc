"""Which surface rims vignette a path: where a polynomial render must clip besides the stop.

Takes a lens, a path and a wavelength; returns indices of the path's events (other than its
meetings with the aperture stop, which every system outputs) whose rims clip the rays that
would otherwise land on the sensor, found by one exact trace of domain rays without clipping.
Rims clip overlapping sets of rays, so the events are chosen greedily (the rim that clips
most of the rays not yet clipped, then the next) until what is left unclipped is below
``min_fraction`` of the landing rays. The renderer asks the polynomial systems for the squared
hit radius at those events (``rim{e}_r2``) and clips there, as the exact tracer does at
every rim.
"""

from __future__ import annotations

import functools

import numpy as np

from .domain import on_sensor, sample_domain
from .lens.model import Lens
from .path import reflections_of
from .trace import trace

__all__ = ["clipping_events"]


def clipping_events(lens: Lens, ghost, wavelength_nm: float = 550.0, samples: int = 30_000,
                    min_fraction: float = 1e-3) -> tuple[int, ...]:
    """The rims (event indices, in path order) that together clip all but ``min_fraction`` of
    the rays that land on the sensor and should be clipped (``samples`` domain rays, fixed
    seed)."""
    return _clipping_events(lens, reflections_of(ghost), float(wavelength_nm), int(samples),
                            float(min_fraction))


@functools.lru_cache(maxsize=256)
def _clipping_events(lens, refl, wavelength_nm, samples, min_fraction) -> tuple[int, ...]:
    rays = sample_domain(lens, samples, np.random.default_rng(17))
    result = trace(lens, rays, wavelength_nm, ghost=refl, clip=False, return_hits=True)
    lands = result.valid & on_sensor(lens, result.rays[:, :2])
    if not lands.any():
        return ()
    clips = {}
    for k, (event, hit) in enumerate(zip(result.events, result.hits, strict=True)):
        if event.surface == lens.stop_index:
            continue
        radius = lens.surfaces[event.surface].semi_aperture
        outside = hit[lands, 0] ** 2 + hit[lands, 1] ** 2 > radius**2
        if outside.any():
            clips[k] = outside
    remaining = np.any(list(clips.values()), axis=0) if clips else np.zeros(0, bool)
    chosen: list[int] = []
    limit = min_fraction * int(lands.sum())
    while remaining.sum() > limit:
        best = max(clips, key=lambda k: int((clips[k] & remaining).sum()))
        chosen.append(best)
        remaining &= ~clips.pop(best)
    return tuple(sorted(chosen))
