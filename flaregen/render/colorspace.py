"""Output colour spaces: the renderer's linear Rec.709 and ACEScg, with their EXR
chromaticities.

The renderer folds spectra into linear Rec.709 (sRGB primaries, D65 white). An output space is
its primaries and white point (CIE xy, the order of the EXR ``chromaticities`` attribute: red,
green, blue, white); pixels go from Rec.709 into it through CIE XYZ, with a Bradford
chromatic adaptation between the two white points, so the white of one space is the white of
the other.
"""

from __future__ import annotations

import numpy as np

from ..errors import OptionError

__all__ = ["COLORSPACES", "chromaticities", "conversion_matrix", "to_colorspace"]

#: name -> (xr, yr, xg, yg, xb, yb, xw, yw)
COLORSPACES = {
    "rec709": (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290),   # ITU-R BT.709, D65
    "acescg": (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767),  # AP1, ACES white
}
_BRADFORD = np.array([[0.8951, 0.2664, -0.1614],
                      [-0.7502, 1.7135, 0.0367],
                      [0.0389, -0.0685, 1.0296]])


def chromaticities(name: str) -> tuple[float, ...]:
    """The EXR ``chromaticities`` of the colour space ``name``."""
    if name not in COLORSPACES:
        raise OptionError(f"colour space {name!r}; accepted: {', '.join(COLORSPACES)}")
    return COLORSPACES[name]


def _xyz(x: float, y: float) -> np.ndarray:
    return np.array([x / y, 1.0, (1.0 - x - y) / y])


def _rgb_to_xyz(chroma: tuple[float, ...]) -> np.ndarray:
    primaries = np.column_stack([_xyz(chroma[2 * i], chroma[2 * i + 1]) for i in range(3)])
    scale = np.linalg.solve(primaries, _xyz(chroma[6], chroma[7]))
    return primaries * scale


def conversion_matrix(target: str, source: str = "rec709") -> np.ndarray:
    """The 3x3 matrix taking linear ``source`` RGB to linear ``target`` RGB (column vectors)."""
    src, dst = chromaticities(source), chromaticities(target)
    cone_src = _BRADFORD @ _xyz(src[6], src[7])
    cone_dst = _BRADFORD @ _xyz(dst[6], dst[7])
    adapt = np.linalg.inv(_BRADFORD) @ np.diag(cone_dst / cone_src) @ _BRADFORD
    return np.linalg.inv(_rgb_to_xyz(dst)) @ adapt @ _rgb_to_xyz(src)


def to_colorspace(image: np.ndarray, target: str) -> np.ndarray:
    """An (H, W, 3) linear Rec.709 image in the colour space ``target`` (float32)."""
    if chromaticities(target) == COLORSPACES["rec709"]:
        return np.asarray(image, dtype=np.float32)
    m = conversion_matrix(target).astype(np.float32)
    return np.asarray(image, dtype=np.float32) @ m.T
