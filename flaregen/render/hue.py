"""Colour statistics of ghosts: how much their hues spread, across ghosts and within each.

Takes per-ghost layers (H, W, 3) linear RGB; returns hue and saturation figures (HSV of the
linear values, hue in degrees). Spreads are circular standard deviations,
sqrt(-2 ln |mean of e^{i h}|) (Mardia & Jupp, "Directional Statistics", 2000, sec. 2.3.4),
weighted as stated: across ghosts, each ghost's power-weighted mean colour counts once;
within a ghost, each pixel above 1 % of the ghost's peak counts by its luminance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GhostColours", "circular_std_deg", "ghost_colours", "hue_saturation"]


def hue_saturation(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HSV hue (degrees, 0..360) and saturation of RGB values (..., 3)."""
    rgb = np.asarray(rgb, dtype=float)
    hi, lo = rgb.max(axis=-1), rgb.min(axis=-1)
    chroma = hi - lo
    r, g, b = np.moveaxis(rgb, -1, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(hi == r, ((g - b) / chroma) % 6.0,
                     np.where(hi == g, (b - r) / chroma + 2.0, (r - g) / chroma + 4.0))
        s = np.where(hi > 0, chroma / hi, 0.0)
    return np.nan_to_num(60.0 * h) % 360.0, s


def circular_std_deg(hues_deg, weights=None) -> float:
    """Circular standard deviation of angles in degrees (``weights`` default 1)."""
    h = np.radians(np.asarray(hues_deg, dtype=float))
    w = np.ones_like(h) if weights is None else np.asarray(weights, dtype=float)
    if not w.sum() > 0:
        return 0.0
    resultant = abs(np.sum(w * np.exp(1j * h)) / w.sum())
    return math.degrees(math.sqrt(-2.0 * math.log(max(resultant, 1e-300))))


@dataclass(frozen=True)
class GhostColours:
    hues_deg: np.ndarray          # per ghost: the hue of its mean colour
    saturations: np.ndarray       # per ghost: the saturation of its mean colour
    across_std_deg: float         # circular std of the ghosts' hues
    within_std_deg: np.ndarray    # per ghost: luminance-weighted std of its pixels' hues

    @property
    def median_within_deg(self) -> float:
        return float(np.median(self.within_std_deg)) if self.within_std_deg.size else 0.0


def ghost_colours(layers: list[np.ndarray]) -> GhostColours:
    """The colour figures of ghost layers (empty layers are skipped)."""
    hues, sats, within = [], [], []
    for layer in layers:
        lum = layer.mean(axis=-1)
        if not lum.max() > 0:
            continue
        h, s = hue_saturation(layer.reshape(-1, 3).sum(axis=0))
        hues.append(float(h))
        sats.append(float(s))
        bright = lum > 0.01 * lum.max()
        ph, _ = hue_saturation(layer[bright])
        within.append(circular_std_deg(ph, lum[bright]))
    return GhostColours(np.array(hues), np.array(sats), circular_std_deg(hues), np.array(within))
