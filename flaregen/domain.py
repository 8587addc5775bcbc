"""The input domain of a lens and exact-traced samples of it.

The domain (the public convention): positions uniform over the entrance disc of radius
``lens.entrance_radius`` on z = 0, directions uniform over the disc |(dx, dy)| <= sin(field)
with ``field`` the sensor's half-diagonal field angle, and for spectral systems wavelengths
uniform over 440-660 nm. :func:`landing_samples` draws batches of domain rays, traces them
exactly and keeps the rays that pass every aperture and the stop and land on the sensor, until
it has as many as asked for (ghosts of real lenses keep under 1 % of uniform rays).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .lens.model import Lens
from .path import reflections_of
from .trace import trace

__all__ = ["SPECTRAL_RANGE_NM", "LandingSamples", "landing_samples", "on_sensor",
           "sample_domain"]

SPECTRAL_RANGE_NM = (440.0, 660.0)


def _disc(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi)])


def sample_domain(lens: Lens, n: int, rng: np.random.Generator,
                  spectral: bool = False) -> np.ndarray:
    """``n`` uniform domain rays (N, 4), or (N, 5) with a wavelength column if ``spectral``."""
    cols = [_disc(rng, n, lens.entrance_radius), _disc(rng, n, lens.field_sine)]
    if spectral:
        cols.append(rng.uniform(*SPECTRAL_RANGE_NM, n)[:, None])
    return np.hstack(cols)


def on_sensor(lens: Lens, xy: np.ndarray) -> np.ndarray:
    """Whether sensor-plane points (N, 2) lie on the sensor (NaN counts as off)."""
    half_w, half_h = 0.5 * lens.sensor.width_mm, 0.5 * lens.sensor.height_mm
    with np.errstate(invalid="ignore"):
        return (np.abs(xy[:, 0]) <= half_w) & (np.abs(xy[:, 1]) <= half_h)


@dataclass(frozen=True)
class LandingSamples:
    """Domain rays that the exact tracer carries onto the sensor.

    Attributes:
        inputs: (N, 4) rays, or (N, 5) with the wavelength in nm.
        exact: (N, 4) exact sensor-plane rays.
        stop_points: (N, k, 2) exact stop crossings.
        hits: (N, events, 2) exact (x, y) at every event of the path.
        cosines: (N, events) exact incidence cosines at every event of the path.
        drawn: how many domain rays were drawn to find them.
        landed: how many of the drawn rays landed (>= len(inputs): the last batch may overshoot).
    """

    inputs: np.ndarray
    exact: np.ndarray
    stop_points: np.ndarray
    hits: np.ndarray
    cosines: np.ndarray
    drawn: int
    landed: int

    @property
    def count(self) -> int:
        return len(self.inputs)

    @property
    def landing_fraction(self) -> float:
        return self.landed / max(self.drawn, 1)


def landing_samples(lens: Lens, ghost, wavelength_nm, count: int, seed: int = 0,
                    max_draws: int = 4_000_000, batch: int = 50_000) -> LandingSamples:
    """Draw domain rays until ``count`` land on the sensor (or ``max_draws`` are used).

    ``wavelength_nm``: one wavelength; None to draw a wavelength per ray over 440-660 nm (for
    spectral systems); or a sequence of wavelengths, one drawn per ray among them (a shared
    sample of a path at several wavelengths, traced in one batched call). With a wavelength
    per ray, ``inputs`` has it as a fifth column. Results are cached per arguments
    (read-only arrays), so measuring several degrees of one path traces once.
    """
    refl = reflections_of(ghost)
    if wavelength_nm is None or np.ndim(wavelength_nm) == 0:
        wl = None if wavelength_nm is None else float(wavelength_nm)
    else:
        wl = tuple(float(w) for w in wavelength_nm)
    return _landing_samples(lens, refl, wl, int(count), int(seed), int(max_draws), int(batch))


@functools.lru_cache(maxsize=64)
def _landing_samples(lens, ghost, wavelength_nm, count, seed, max_draws, batch):
    rng = np.random.default_rng(seed)
    choices = np.array(wavelength_nm) if isinstance(wavelength_nm, tuple) else None
    spectral = wavelength_nm is None or choices is not None
    kept_in, kept_out, kept_stop, kept_hits, kept_cos, drawn = [], [], [], [], [], 0
    have = 0
    while have < count and drawn < max_draws:
        n = int(min(batch, max_draws - drawn))
        x = sample_domain(lens, n, rng, spectral)
        if choices is not None:
            x[:, 4] = choices[rng.integers(0, len(choices), n)]
        wl = x[:, 4] if spectral else wavelength_nm
        result = trace(lens, x[:, :4], wl, ghost=ghost, return_hits=True)
        ok = result.valid & on_sensor(lens, result.rays[:, :2])
        kept_in.append(x[ok])
        kept_out.append(result.rays[ok])
        kept_stop.append(result.stop_points[ok])
        kept_hits.append(np.stack([h[ok, :2] for h in result.hits], axis=1))
        kept_cos.append(np.stack([c[ok] for c in result.cosines], axis=1))
        have += int(ok.sum())
        drawn += n
    arrays = [np.concatenate(kept)[:count]
              for kept in (kept_in, kept_out, kept_stop, kept_hits, kept_cos)]
    for arr in arrays:
        arr.setflags(write=False)
    return LandingSamples(*arrays, drawn=drawn, landed=have)
