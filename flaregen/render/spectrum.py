"""Spectral sampling and colour: CIE 1931 matching functions, linear sRGB, RGB to spectra.

- The CIE 1931 2-degree colour matching functions by the multi-lobe Gaussian fit of Wyman,
  Sloan and Shirley, "Simple Analytic Approximations to the CIE XYZ Color Matching Functions",
  JCGT 2(2), 2013 (their equations 2-4).
- XYZ to linear sRGB (D65) by the IEC 61966-2-1 matrix.
- :func:`channel_weights` gives, per rendered wavelength, the linear-sRGB contribution of unit
  spectral power, normalised so that a flat spectrum of 1 has luminance Y = 1.
- :func:`rgb_to_spectra` turns RGB colours into spectra at the rendered wavelengths: the
  minimum-norm spectrum whose rendering through :func:`channel_weights` is exactly that RGB
  (so a source pixel seen through an ideal lens keeps its colour). Such spectra can dip below
  zero for saturated colours; :func:`gamut_fix` is the seed's remedy for the resulting
  negative pixels: every channel is raised to at least 2 % of the pixel's largest channel.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GAMUT_FLOOR", "XYZ_TO_SRGB", "channel_weights", "cie_xyz", "gamut_fix",
           "rgb_to_spectra"]

XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])

# (amplitude, centre nm, width below centre, width above centre) per lobe (Wyman et al. 2013)
_LOBES = {
    "x": ((1.056, 599.8, 37.9, 31.0), (0.362, 442.0, 16.0, 26.7), (-0.065, 501.1, 20.4, 26.2)),
    "y": ((0.821, 568.8, 46.9, 40.5), (0.286, 530.9, 16.3, 31.1)),
    "z": ((1.217, 437.0, 11.8, 36.0), (0.681, 459.0, 26.0, 13.8)),
}


GAMUT_FLOOR = 0.02  # gamut_fix: each channel >= this times the pixel's largest


def _lobe(wl: np.ndarray, centre: float, below: float, above: float) -> np.ndarray:
    t = (wl - centre) / np.where(wl < centre, below, above)
    return np.exp(-0.5 * t * t)


def cie_xyz(wavelength_nm) -> np.ndarray:
    """CIE 1931 x-bar, y-bar, z-bar at the wavelengths: shape (N, 3)."""
    wl = np.atleast_1d(np.asarray(wavelength_nm, dtype=float))
    cols = [sum(a * _lobe(wl, c, lo, hi) for a, c, lo, hi in _LOBES[k]) for k in "xyz"]
    return np.column_stack(cols)


def _interval_weights(wl: np.ndarray) -> np.ndarray:
    """Trapezoid-like widths of the wavelength samples (1 for a single sample)."""
    if len(wl) == 1:
        return np.ones(1)
    edges = np.concatenate([[wl[0]], 0.5 * (wl[1:] + wl[:-1]), [wl[-1]]])
    return np.diff(edges)


def channel_weights(wavelengths_nm) -> np.ndarray:
    """(L, 3) linear-sRGB contribution of unit spectral power at each wavelength."""
    wl = np.asarray(wavelengths_nm, dtype=float)
    xyz = cie_xyz(wl) * _interval_weights(wl)[:, None]
    xyz = xyz / xyz[:, 1].sum()
    return xyz @ XYZ_TO_SRGB.T


def rgb_to_spectra(rgb, weights: np.ndarray, inverse: np.ndarray | None = None) -> np.ndarray:
    """Minimum-norm spectra (N, L) whose rendering ``spectra @ weights`` is exactly ``rgb``
    (N, 3) (least squares when fewer than three wavelengths cannot reach every colour);
    ``inverse``: ``numpy.linalg.pinv(weights)`` if the caller keeps it."""
    colours = np.atleast_2d(np.asarray(rgb, dtype=float))
    return colours @ (np.linalg.pinv(weights) if inverse is None else inverse)


def gamut_fix(image: np.ndarray, floor: float = GAMUT_FLOOR,
              out: np.ndarray | None = None) -> np.ndarray:
    """The seed's fix for negative RGB from pure wavelengths: each channel >= floor * max
    (and >= 0); ``out=image`` works in place."""
    top = np.maximum(np.maximum(image[..., 0], image[..., 1]), image[..., 2])  # (a reduction
    np.maximum(top, 0.0, out=top)  # over the 3-long last axis is several times slower)
    top *= floor
    return np.maximum(image, top[..., None], out=out)
