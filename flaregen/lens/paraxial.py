"""Paraxial (first-order) optics of a surface list: ray-transfer matrices, EFL, focus, pupil.

Works in the ray coordinates of the public contract, (x, dx) with dx the x component of the
unit direction, so that the matrices equal the degree-1 part of the polynomial systems:

- translation by a distance t (either direction of travel): [[1, t], [0, 1]];
- refraction at curvature c from index n1 to n2, travelling s = +1 (+z) or -1 (-z):
  [[1, 0], [s c (n1 - n2) / n2, n1 / n2]];
- reflection at curvature c travelling s: [[1, 0], [2 s c, 1]].

Input: plain numbers (curvatures, thicknesses, indices), so that the lens loader can call it
before a :class:`~flaregen.lens.model.Lens` exists.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["efl_and_bfl", "entrance_pupil_radius", "image_distance", "primary_matrix",
           "reflection", "refraction", "translation"]


def translation(t: float) -> np.ndarray:
    return np.array([[1.0, t], [0.0, 1.0]])


def refraction(c: float, n1: float, n2: float, s: int = 1) -> np.ndarray:
    return np.array([[1.0, 0.0], [s * c * (n1 - n2) / n2, n1 / n2]])


def reflection(c: float, s: int = 1) -> np.ndarray:
    return np.array([[1.0, 0.0], [2.0 * s * c, 1.0]])


def primary_matrix(curvatures: Sequence[float], thicknesses: Sequence[float],
                   indices: Sequence[float], upto: int | None = None) -> np.ndarray:
    """Matrix from the plane z = 0 to just after surface ``upto`` (default: the last one).

    ``indices[0]`` is the object space, ``indices[i + 1]`` the space after surface i.
    """
    last = len(curvatures) - 1 if upto is None else upto
    m = np.eye(2)
    for i in range(last + 1):
        m = refraction(curvatures[i], indices[i], indices[i + 1]) @ m
        if i < last:
            m = translation(thicknesses[i]) @ m
    return m


def efl_and_bfl(curvatures, thicknesses, indices) -> tuple[float, float]:
    """Effective and back focal length (mm) for an object at infinity (both ends in air)."""
    m = primary_matrix(curvatures, thicknesses, indices)
    a, c = m[0, 0], m[1, 0]
    if c == 0.0:
        return math.inf, math.inf
    return -1.0 / c, -a / c


def image_distance(curvatures, thicknesses, indices, object_distance: float) -> float:
    """Distance behind the last vertex of the paraxial image of an axial object point at
    ``object_distance`` in front of the first vertex (inf: the back focal length)."""
    if math.isinf(object_distance):
        return efl_and_bfl(curvatures, thicknesses, indices)[1]
    m = primary_matrix(curvatures, thicknesses, indices)
    x, dx = m @ np.array([object_distance, 1.0])
    if dx == 0.0:
        return math.inf
    return -x / dx


def entrance_pupil_radius(curvatures, thicknesses, indices, stop: int,
                          stop_radius: float, object_distance: float = math.inf) -> float:
    """Radius on the plane z = 0 of the beam from the axial object point that fills the stop."""
    if math.isinf(object_distance):
        ray = np.array([1.0, 0.0])
    else:
        ray = np.array([1.0, 1.0 / object_distance])
    m = primary_matrix(curvatures, thicknesses, indices, upto=stop - 1) if stop > 0 else np.eye(2)
    height = (translation(thicknesses[stop - 1]) @ m @ ray)[0] if stop > 0 else 1.0
    return stop_radius / abs(height)
