"""The exact ray equations at one surface, written once for every arithmetic type.

The formulas use only + - * / and :func:`sqrt`, so the same code runs on numpy arrays (the
exact tracer) and on truncated power series (the polynomial transfer systems), which is what
makes the Taylor polynomials the expansions of exactly what the tracer computes.

Surface: with q the point relative to the vertex and c = 1 / R, c |q|^2 - 2 q_z = 0; its unit
normal at a point on it is (c q_x, c q_y, c q_z - 1).
"""

from __future__ import annotations

from .numeric import sqrt

__all__ = ["intersect", "normal", "reflect", "refract"]


def intersect(qx, qy, qz, dx, dy, dz, c: float, s):
    """Distance t along the unit direction d from q to the surface of curvature c.

    Returns (t, discriminant); the root is the one continuous with the flat case,
    t = -C / (B - s sqrt(B^2 - c C)) with B = c q.d - d_z, C = c |q|^2 - 2 q_z and s the sign
    of d_z. A negative discriminant means the ray misses the sphere.
    """
    b = c * (qx * dx + qy * dy + qz * dz) - dz
    cc = c * (qx * qx + qy * qy + qz * qz) - 2.0 * qz
    disc = b * b - c * cc
    return -cc / (b - s * sqrt(disc)), disc


def normal(qx, qy, qz, c: float):
    """Unit normal (pointing to -z at the vertex) at a point q on the surface."""
    return c * qx, c * qy, c * qz - 1.0


def reflect(dx, dy, dz, nx, ny, nz, cos_i):
    """Mirror law d' = d - 2 (d . n) n, with cos_i = -(d . n)."""
    return dx + 2.0 * cos_i * nx, dy + 2.0 * cos_i * ny, dz + 2.0 * cos_i * nz


def refract(dx, dy, dz, nx, ny, nz, cos_i, eta):
    """Vector Snell's law for eta = n_in / n_out, the normal oriented so that cos_i >= 0.

    Returns (d', k) with k = 1 - eta^2 (1 - cos_i^2); k < 0 is total internal reflection.
    """
    k = 1.0 - eta * eta * (1.0 - cos_i * cos_i)
    g = eta * cos_i - sqrt(k)
    return (eta * dx + g * nx, eta * dy + g * ny, eta * dz + g * nz), k
