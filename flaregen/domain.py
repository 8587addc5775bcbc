"""The input domain of a lens and exact-traced samples of it.

The domain (the public convention): positions uniform over the disc of radius
``lens.domain_radius`` on z = 0, which holds every ray that can cross the front element's
clear aperture (the entrance disc for a lens without a stop), directions uniform over the disc
|(dx, dy)| <= sin(field) with ``field`` the sensor's half-diagonal field angle, and for
spectral systems wavelengths uniform over 440-660 nm. The rims and the stop decide which
rays pass, exactly as in the lens: for one light, most of the domain is dark.

:func:`landing_samples` draws domain rays, traces them exactly and keeps the rays that pass
every aperture and the stop and land on the sensor, until it has as many as asked for
(ghosts of real lenses keep under 1 % of uniform rays), drawing them from the path's
:class:`Footprint` (the tube of the domain where they enter) when a uniform pilot finds one.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .lens.model import Lens
from .path import reflections_of
from .trace import trace

__all__ = ["SPECTRAL_RANGE_NM", "Footprint", "LandingSamples", "landing_samples", "on_sensor",
           "sample_domain"]

SPECTRAL_RANGE_NM = (440.0, 660.0)


def _disc(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi)])


def sample_domain(lens: Lens, n: int, rng: np.random.Generator,
                  spectral: bool = False) -> np.ndarray:
    """``n`` uniform domain rays (N, 4), or (N, 5) with a wavelength column if ``spectral``."""
    cols = [_disc(rng, n, lens.domain_radius), _disc(rng, n, lens.field_sine)]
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
                    max_draws: int = 4_000_000, batch: int = 50_000,
                    rims: bool = True) -> LandingSamples:
    """Draw domain rays until ``count`` land on the sensor (or ``max_draws`` are traced).

    ``wavelength_nm``: one wavelength; None to draw a wavelength per ray over 440-660 nm (for
    spectral systems); or a sequence of wavelengths, one drawn per ray among them (a shared
    sample of a path at several wavelengths, traced in one batched call). With a wavelength
    per ray, ``inputs`` has it as a fifth column. ``rims=False`` keeps rays that pass the
    stop and land however far out they cross the rims (traced without clipping). Results are
    cached per arguments (read-only arrays), so measuring several degrees of one path traces
    once.

    The rays are uniform over the domain rays that land. They are drawn from the path's
    :class:`Footprint` when a pilot finds one (a tube of the domain much smaller than it, off
    axis and stopped down), widened and drawn again whenever a landing ray comes near its
    wall; ``drawn`` counts the domain rays that many draws stand for.
    """
    refl = reflections_of(ghost)
    if wavelength_nm is None or np.ndim(wavelength_nm) == 0:
        wl = None if wavelength_nm is None else float(wavelength_nm)
    else:
        wl = tuple(float(w) for w in wavelength_nm)
    return _landing_samples(lens, refl, wl, int(count), int(seed), int(max_draws), int(batch),
                            bool(rims))


PILOT_RAYS = 20_000   # uniform domain rays that look for a path's footprint
PILOT_MIN = 8         # landing pilot rays a footprint is fitted to (else: the whole domain)
WALL = 0.85           # a landing ray beyond this fraction of the tube's radius widens it


@dataclass(frozen=True)
class Footprint:
    """Where a path's landing rays enter the domain: within ``radius`` (mm) of a centre that
    is an affine function of the direction (and wavelength), fitted to the landing rays of a
    uniform pilot. Off axis and stopped down, a tube of a few per cent of the domain."""

    weights: np.ndarray  # (features, 2): centre = features(rays) @ weights
    radius: float

    @staticmethod
    def features(rays: np.ndarray) -> np.ndarray:
        cols = [rays[:, 2], rays[:, 3], np.ones(len(rays))]
        if rays.shape[1] > 4:
            cols.insert(2, (rays[:, 4] - 550.0) / 110.0)
        return np.column_stack(cols)

    def offsets(self, rays: np.ndarray) -> np.ndarray:
        """Distance (mm) of each ray's entrance position from the tube's centre line."""
        return np.hypot(*(rays[:, :2] - self.features(rays) @ self.weights).T)

    def draw(self, lens: Lens, n: int, rng: np.random.Generator, spectral: bool) -> np.ndarray:
        """``n`` rays uniform over the tube, then those inside the domain disc."""
        rays = sample_domain(lens, n, rng, spectral)
        rays[:, :2] = self.features(rays) @ self.weights + _disc(rng, n, self.radius)
        return rays[np.hypot(rays[:, 0], rays[:, 1]) <= lens.domain_radius]

    def share(self, lens: Lens) -> float:
        """The tube's position area over the domain's: domain rays per tube ray."""
        return (self.radius / lens.domain_radius) ** 2


def _lands(lens: Lens, result, rims: bool) -> np.ndarray:
    ok = result.valid & on_sensor(lens, result.rays[:, :2])
    if not rims and lens.stop_index is not None:
        limit = lens.surfaces[lens.stop_index].semi_aperture ** 2
        with np.errstate(invalid="ignore"):
            for k in range(result.stop_points.shape[1]):
                ok &= (result.stop_points[:, k] ** 2).sum(axis=1) <= limit
    return ok


def _traced(lens, ghost, rays, wavelength_nm, rims: bool):
    wl = rays[:, 4] if rays.shape[1] > 4 else wavelength_nm
    result = trace(lens, rays[:, :4], wl, ghost=ghost, clip=rims, return_hits=True)
    return result, _lands(lens, result, rims)


@dataclass(frozen=True)
class _Wavelengths:
    """How a batch gets its wavelengths: one for all (``spectral`` False), one drawn per ray
    over 440-660 nm, or one per ray among ``choices``."""

    fixed: float | None
    choices: np.ndarray | None

    @property
    def spectral(self) -> bool:
        return self.fixed is None

    def domain(self, lens: Lens, n: int, rng: np.random.Generator,
               footprint: Footprint | None = None) -> np.ndarray:
        """``n`` rays of the domain (or of ``footprint``'s tube, those inside the domain)."""
        x = (sample_domain(lens, n, rng, self.spectral) if footprint is None
             else footprint.draw(lens, n, rng, self.spectral))
        if self.choices is not None:
            x[:, 4] = self.choices[rng.integers(0, len(self.choices), len(x))]
        return x


def _pilot_footprint(lens, ghost, waves: _Wavelengths, rims, rng,
                     max_draws: int) -> tuple[Footprint | None, int]:
    """The footprint of the landing rays of :data:`PILOT_RAYS` uniform rays (then of ten
    times as many if too few land and ``max_draws`` allows ten times that) and how many rays
    were traced; None if too few land, or if the tube would not be much smaller than the
    domain."""
    traced, landed = 0, np.zeros((0, 5))
    sizes = [n for n in (PILOT_RAYS, 10 * PILOT_RAYS) if 10 * n <= max_draws] or [PILOT_RAYS]
    for n in sizes:
        rays = waves.domain(lens, n, rng)
        _, ok = _traced(lens, ghost, rays, waves.fixed, rims)
        traced, landed = traced + n, rays[ok]
        if len(landed) >= PILOT_MIN:
            break
    else:
        return None, traced
    weights = np.linalg.lstsq(Footprint.features(landed), landed[:, :2], rcond=None)[0]
    fp = Footprint(weights, 1.0)
    radius = 1.25 * float(fp.offsets(landed).max()) + 0.05 * lens.domain_radius
    return (Footprint(weights, radius) if radius < 0.7 * lens.domain_radius else None), traced


@functools.lru_cache(maxsize=64)
def _landing_samples(lens, ghost, wavelength_nm, count, seed, max_draws, batch, rims):
    rng = np.random.default_rng(seed)
    waves = (_Wavelengths(None, np.array(wavelength_nm)) if isinstance(wavelength_nm, tuple)
             else _Wavelengths(wavelength_nm, None))
    footprint, traced = _pilot_footprint(lens, ghost, waves, rims, rng, max_draws)
    while True:
        kept: list[list[np.ndarray]] = [[], [], [], [], []]
        have = drawn = 0
        widen = False
        while have < count and traced < max_draws:
            n = int(min(batch, max_draws - traced))
            x = waves.domain(lens, n, rng, footprint)
            traced += n
            drawn += n if footprint is None else round(n / footprint.share(lens))
            result, ok = _traced(lens, ghost, x, waves.fixed, rims)
            if footprint is not None and np.any(footprint.offsets(x[ok]) > WALL
                                                * footprint.radius):
                widen = True
                break
            for part, arr in zip(kept, (x[ok], result.rays[ok], result.stop_points[ok],
                                        np.stack([h[ok, :2] for h in result.hits], axis=1),
                                        np.stack([c[ok] for c in result.cosines], axis=1)),
                                 strict=True):
                part.append(arr)
            have += int(ok.sum())
        if not widen:
            break
        radius = 1.5 * footprint.radius  # the landing rays reach its wall: start again wider
        footprint = Footprint(footprint.weights, radius) if radius < 0.7 * lens.domain_radius \
            else None
    if not kept[0]:  # keep the shapes of the path's columns
        empty = np.zeros((0, 5 if waves.spectral else 4))
        result, _ = _traced(lens, ghost, empty, 550.0 if waves.spectral else waves.fixed, rims)
        kept = [[empty], [result.rays], [result.stop_points],
                [np.zeros((0, len(result.events), 2))], [np.zeros((0, len(result.events)))]]
    arrays = [np.concatenate(part)[:count] for part in kept]
    for arr in arrays:
        arr.setflags(write=False)
    return LandingSamples(*arrays, drawn=drawn, landed=have)
