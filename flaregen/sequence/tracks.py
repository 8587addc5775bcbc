"""Keyframe tracks: values at key frames in, the value at any frame out.

A :class:`Track` holds strictly increasing key frames, each with a tuple of numbers, and an
interpolation: ``linear``, ``spline`` (monotone cubic Hermite, Fritsch-Carlson tangents as
in PCHIP: it passes through every key, never overshoots between two keys and keeps monotone
data monotone, so an intensity or an f-number stays inside its keys' range) or ``step``
(hold each key's value until the next key). Before the first key and after the last the
track holds the end value. Each component is interpolated on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["INTERPOLATIONS", "Track"]

INTERPOLATIONS = ("linear", "spline", "step")


@dataclass(frozen=True)
class Track:
    """``frames`` strictly increasing; ``values[k]`` the numbers at ``frames[k]``."""

    frames: tuple[int, ...]
    values: tuple[tuple[float, ...], ...]
    interpolation: str = "linear"

    def __post_init__(self) -> None:
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, "
                             f"got {self.interpolation!r}")
        if not self.frames or len(self.frames) != len(self.values):
            raise ValueError("a track needs one value tuple per key frame, at least one")
        if any(b <= a for a, b in zip(self.frames, self.frames[1:], strict=False)):
            raise ValueError(f"key frames must increase strictly, got {list(self.frames)}")

    def at(self, frame: float) -> tuple[float, ...]:
        """The interpolated values at ``frame``."""
        f = self.frames
        if frame <= f[0]:
            return self.values[0]
        if frame >= f[-1]:
            return self.values[-1]
        k = max(i for i in range(len(f) - 1) if f[i] <= frame)
        if self.interpolation == "step":
            return self.values[k]
        s = (frame - f[k]) / (f[k + 1] - f[k])
        if self.interpolation == "linear":
            return tuple(a + s * (b - a)
                         for a, b in zip(self.values[k], self.values[k + 1], strict=True))
        return tuple(_hermite(f, [v[c] for v in self.values], k, s)
                     for c in range(len(self.values[0])))


def _slopes(t: list[int], y: list[float]) -> list[float]:
    """Fritsch-Carlson tangents at every key (PCHIP's, with its shape-keeping end rule)."""
    n = len(t)
    h = [t[i + 1] - t[i] for i in range(n - 1)]
    d = [(y[i + 1] - y[i]) / h[i] for i in range(n - 1)]
    if n == 2:
        return [d[0], d[0]]
    m = [0.0] * n
    for i in range(1, n - 1):
        if d[i - 1] * d[i] > 0:
            w1, w2 = 2 * h[i] + h[i - 1], h[i] + 2 * h[i - 1]
            m[i] = (w1 + w2) / (w1 / d[i - 1] + w2 / d[i])
    m[0] = _end_slope(h[0], h[1], d[0], d[1])
    m[-1] = _end_slope(h[-1], h[-2], d[-1], d[-2])
    return m


def _end_slope(h0: float, h1: float, d0: float, d1: float) -> float:
    m = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    if math.copysign(1, m) != math.copysign(1, d0) or d0 == 0:
        return 0.0
    if math.copysign(1, d0) != math.copysign(1, d1) and abs(m) > 3 * abs(d0):
        return 3 * d0
    return m


def _hermite(t: tuple[int, ...], y: list[float], k: int, s: float) -> float:
    m = _slopes(list(t), y)
    h = t[k + 1] - t[k]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * y[k] + h10 * h * m[k] + h01 * y[k + 1] + h11 * h * m[k + 1]
