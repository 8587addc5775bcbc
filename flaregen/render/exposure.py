"""Exposure of a flare render: what a photograph would show, and a range half floats keep.

- :func:`auto_exposure_ev` picks the exposure (EV, display value = power x 2^EV before the
  tone curve) at which the brightest ghosts reach the shoulder of the tone curve: the light's
  own image is blown out, as it is in a photograph, the ghosts are visible and the
  background, where no light lands, stays black. The ghosts' brightness is the 99.9th
  percentile of the ghost layer's luminance over the pixels it lights (robust to single hot
  pixels); a render without ghosts exposes its primary image instead. Ghosts that fill the
  frame evenly (a veil, as the seed's doublet makes) are a haze, not patches: the key is
  divided by 1 + (m / 0.3)^4, m the frame's median over that percentile (1.01 for the
  default scene's m = 0.1; 82 for a veil's m = 0.9).
- :func:`pixel_scale` is the power of two that brings the ghosts' peak near 1, so that EXR
  pixel values (power x scale) sit in the range half floats resolve (6e-8 .. 65504) while
  the ghosts keep 1e-3 of their peak above the smallest half; the scale is exact (a power
  of two) and recorded in the file's metadata.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["AUTO_KEY", "auto_exposure_ev", "luminance", "percentile", "pixel_scale"]

AUTO_KEY = 1.2  # display value (before the tone curve) of the ghosts' bright pixels
PERCENTILE = 99.9
EVEN = 0.3  # a frame whose median is this fraction of its bright level counts as half veil


def luminance(image: np.ndarray) -> np.ndarray:
    """The mean of the three channels in float64, ``((r + g) + b) / 3``: the value (and the
    order of the additions) of ``image.astype(float64).mean(axis=-1)``, five times faster."""
    rgb = np.asarray(image)
    lum = np.add(rgb[..., 0], rgb[..., 1], dtype=np.float64)
    lum += rgb[..., 2]
    lum /= 3.0
    return lum


def percentile(values: np.ndarray, q: float) -> float:
    """The ``q``-th percentile of a non-empty 1-D float64 array, numpy's default (linear)
    method to the last bit, by one partition in place (``values`` is reordered;
    ``np.percentile`` copies it and imports ``numpy.ma``, 0.02 s, on its first call)."""
    n = values.size
    virtual = (n - 1) * (q / 100.0)
    below = min(max(math.floor(virtual), 0), n - 1)
    above = min(below + 1, n - 1)
    values.partition((below, above) if above != below else below)
    a, b = float(values[below]), float(values[above])
    t = virtual - below
    return b - (b - a) * (1.0 - t) if t >= 0.5 else a + (b - a) * t


def _reference(ghost_image, image) -> tuple[float, float]:
    """The bright level (99.9th percentile of lit pixels) and the frame's median."""
    for candidate in (ghost_image, image):
        if candidate is None:
            continue
        lum = luminance(candidate)
        lit = lum[lum > 0]
        if lit.size:
            return percentile(lit, PERCENTILE), float(np.median(lum, overwrite_input=True))
    return 1.0, 0.0


def auto_exposure_ev(image: np.ndarray, ghost_image: np.ndarray | None) -> float:
    """The automatic exposure in EV (see the module docstring)."""
    bright, median = _reference(ghost_image, image)
    evenness = min(max(median / bright, 0.0), 1.0)
    return math.log2(AUTO_KEY / (1.0 + (evenness / EVEN) ** 4) / bright)


def pixel_scale(image: np.ndarray, ghost_image: np.ndarray | None) -> float:
    """2^k with the ghosts' peak (else the image's) times 2^k near 1."""
    source = ghost_image if ghost_image is not None and np.any(ghost_image > 0) else image
    peak = float(np.max(source)) if np.size(source) else 0.0
    if not peak > 0.0 or not math.isfinite(peak):
        return 1.0
    return 2.0 ** round(-math.log2(peak))
