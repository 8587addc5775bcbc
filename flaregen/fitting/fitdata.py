"""Exact-traced rays for piecewise and per-light fits, and the fixed held-out test sets.

Takes a lens, a path, a wavelength and a box of *normalised* inputs (u = x / R, y / R,
dx / sin(field), dy / sin(field), R the domain radius) or a fixed light direction; returns
:class:`~flaregen.domain.LandingSamples` of domain rays inside the box that the exact tracer
carries onto the sensor. Two kinds of landing:

- ``margin=None``: the ray passes every rim and the stop and lands on the sensor (what
  accuracy is measured on);
- ``margin=m``: the ray, traced without clipping, stays within (1 + m) of every rim and the
  stop and lands within a margin of the sensor (what fits are made on: a kernel must stay
  right a little beyond the rims and the stop, where the renderer clips with its own outputs).

:func:`heldout` is the one test set: :data:`HELDOUT_RAYS` clipped landing rays drawn with a
seed no fit uses, over the whole domain or at one light direction.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..domain import LandingSamples, on_sensor
from ..lens.model import Lens
from ..path import reflections_of
from ..trace import trace

__all__ = ["HELDOUT_RAYS", "HELDOUT_SEED", "box_samples", "heldout", "light_direction",
           "normalised", "raw_scales"]

HELDOUT_RAYS = 100_000
HELDOUT_SEED = 2_000_029


def raw_scales(lens: Lens) -> np.ndarray:
    """Raw units of one normalised unit per input (x, y, dx, dy)."""
    r, s = lens.domain_radius, lens.field_sine
    return np.array([r, r, s, s])


def normalised(lens: Lens, rays: np.ndarray) -> np.ndarray:
    """Normalised inputs (N, 4) of raw rays (N, 4)."""
    return np.asarray(rays)[:, :4] / raw_scales(lens)


def _draw(rng, n: int, lo: np.ndarray, hi: np.ndarray, direction) -> np.ndarray:
    """``n`` normalised points uniform in the box ``lo..hi`` (2 or 4 dims) inside the unit
    disc(s); with ``direction`` (normalised, 2) the direction columns are fixed."""
    u = rng.uniform(lo, hi, size=(n, len(lo)))
    keep = u[:, 0] ** 2 + u[:, 1] ** 2 <= 1.0
    if direction is None:
        keep &= u[:, 2] ** 2 + u[:, 3] ** 2 <= 1.0
    else:
        u = np.column_stack([u[:, :2], np.broadcast_to(direction, (n, 2))])
    return u[keep]


def box_samples(lens: Lens, ghost, wavelength_nm: float, lo, hi, count: int, seed: int,
                direction=None, margin: float | None = None, max_draws: int = 400_000,
                batch: int = 20_000) -> LandingSamples:
    """Up to ``count`` landing rays uniform in the normalised box ``lo..hi`` (4 dims, or 2
    pupil dims with ``direction``, the light's normalised (dx, dy)), cached per arguments.

    ``margin=None``: rays that pass every rim and the stop and land on the sensor; a number
    m: rays traced without clipping whose hit radius is within (1 + m) of every rim's and the
    stop's semi-aperture and that land within m times the sensor's half-diagonal of it."""
    key = (tuple(map(float, lo)), tuple(map(float, hi)),
           None if direction is None else tuple(map(float, direction)))
    return _box_samples(lens, reflections_of(ghost), float(wavelength_nm), *key, int(count),
                        int(seed), None if margin is None else float(margin), int(max_draws),
                        int(batch))


def _lands(lens: Lens, result, margin: float | None) -> np.ndarray:
    if margin is None:
        return result.valid & on_sensor(lens, result.rays[:, :2])
    grow = 1.0 + margin
    half = np.array([lens.sensor.width_mm, lens.sensor.height_mm]) / 2
    pad = margin * float(np.hypot(*half))
    with np.errstate(invalid="ignore"):
        ok = result.valid & np.all(np.abs(result.rays[:, :2]) <= half + pad, axis=1)
        for event, hit in zip(result.events, result.hits, strict=True):
            limit = (grow * lens.surfaces[event.surface].semi_aperture) ** 2
            ok &= hit[:, 0] ** 2 + hit[:, 1] ** 2 <= limit
    return ok


# a fit reuses a box's rays while it fits and validates that piece; older entries are dead
# weight (a long per-light build held 5 GB with 4096 entries)
@functools.lru_cache(maxsize=256)
def _box_samples(lens, ghost, wl, lo, hi, direction, count, seed, margin, max_draws,
                 batch) -> LandingSamples:
    rng = np.random.default_rng(seed)
    lo, hi = np.array(lo), np.array(hi)
    scales = raw_scales(lens)
    parts: list[list[np.ndarray]] = [[], [], [], [], []]
    have = drawn = 0
    n = batch
    while have < count and drawn < max_draws:
        u = _draw(rng, n, lo, hi, direction)
        drawn += n
        if not len(u):
            break  # the box misses the domain
        result = trace(lens, u * scales, wl, ghost=ghost, clip=margin is None,
                       return_hits=True)
        ok = _lands(lens, result, margin)
        for part, arr in zip(parts, (u[ok] * scales, result.rays[ok], result.stop_points[ok],
                                     np.stack([h[ok, :2] for h in result.hits], axis=1),
                                     np.stack([c[ok] for c in result.cosines], axis=1)),
                             strict=True):
            part.append(arr)
        have += int(ok.sum())
        # the next batch aims at what is missing, at the landing fraction seen so far
        n = int(np.clip(1.3 * (count - have) * drawn / max(have, 1), 1000, batch))
    if not parts[0]:  # keep the shapes of the path's stop and hit columns
        result = trace(lens, np.zeros((0, 4)), wl, ghost=ghost, return_hits=True)
        parts = [[np.zeros((0, 4))], [result.rays], [result.stop_points],
                 [np.zeros((0, len(result.events), 2))], [np.zeros((0, len(result.events)))]]
    arrays = [np.concatenate(p)[:count] for p in parts]
    for arr in arrays:
        arr.setflags(write=False)
    return LandingSamples(*arrays, drawn=drawn, landed=have)


def heldout(lens: Lens, ghost, wavelength_nm: float = 550.0, direction_deg=None,
            count: int = HELDOUT_RAYS) -> LandingSamples:
    """The fixed held-out set: ``count`` clipped landing rays over the whole domain, or over
    the pupil at the light direction ``direction_deg`` (theta_x, theta_y in degrees)."""
    if direction_deg is None:
        return box_samples(lens, ghost, wavelength_nm, (-1, -1, -1, -1), (1, 1, 1, 1), count,
                           HELDOUT_SEED, max_draws=200 * count, batch=100_000)
    return box_samples(lens, ghost, wavelength_nm, (-1, -1), (1, 1), count, HELDOUT_SEED,
                       direction=light_direction(lens, direction_deg),
                       max_draws=200 * count, batch=100_000)


def light_direction(lens: Lens, direction_deg) -> np.ndarray:
    """The normalised (dx, dy) of a point light at field angles (theta_x, theta_y) in degrees
    (the direction (tan theta_x, tan theta_y, 1) made unit, as point lights define it)."""
    v = np.array([math.tan(math.radians(float(direction_deg[0]))),
                  math.tan(math.radians(float(direction_deg[1]))), 1.0])
    return (v / np.linalg.norm(v))[:2] / lens.field_sine
