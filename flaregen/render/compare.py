"""Image metrics of the seed (section 5.3.1) and a difference image.

Takes two (H, W, 3) images; returns L1, L2 and L-infinity distances of the images as vectors,
their cosine similarity, and the per-pixel Euclidean (RGB) difference image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ImageError

__all__ = ["ImageMetrics", "compare_images", "difference_image"]


@dataclass(frozen=True)
class ImageMetrics:
    l1: float
    l2: float
    linf: float
    cosine: float
    reference_max: float

    def as_dict(self) -> dict[str, float]:
        return {"L1": self.l1, "L2": self.l2, "Linf": self.linf, "cosine": self.cosine,
                "reference_max": self.reference_max}


def _check(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ImageError(f"cannot compare images of shapes {x.shape} and {y.shape}")
    for name, img in (("first", x), ("second", y)):
        bad = int(np.count_nonzero(~np.isfinite(img)))
        if bad:
            raise ImageError(f"the {name} image has {bad} NaN or infinite values; metrics "
                             "need finite pixels")
    return x, y


def compare_images(a: np.ndarray, b: np.ndarray) -> ImageMetrics:
    """Distances of ``a`` from the reference ``b`` (and their cosine similarity)."""
    x, y = _check(a, b)
    d = (x - y).ravel()
    nx, ny = np.linalg.norm(x), np.linalg.norm(y)
    cosine = float(x.ravel() @ y.ravel() / (nx * ny)) if nx > 0 and ny > 0 else float(nx == ny)
    return ImageMetrics(l1=float(np.abs(d).sum()), l2=float(np.linalg.norm(d)),
                        linf=float(np.abs(d).max(initial=0.0)), cosine=cosine,
                        reference_max=float(np.abs(y).max(initial=0.0)))


def difference_image(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel Euclidean RGB distance, as a grey (H, W, 3) float32 image."""
    x, y = _check(a, b)
    d = np.sqrt(((x - y) ** 2).sum(axis=-1))
    return np.repeat(d[..., None], 3, axis=-1).astype(np.float32)
