"""Independent reference computations used by several tests."""

from __future__ import annotations

import numpy as np


def _path(lens, ghost):
    """(surface, direction, reflect) in path order, derived here from the reflection tuple
    (independently of flaregen.path)."""
    n, events, position, direction = len(lens.surfaces), [], 0, 1
    for target in [*(ghost or ()), None]:
        while True:
            if position == target:
                events.append((position, direction, True))
                direction = -direction
                position += direction
                break
            events.append((position, direction, False))
            position += direction
            if target is None and position == n:
                return events
    raise AssertionError("unreachable")


def abcd_matrix(lens, ghost, wl):
    """Paraxial matrix in (x, dx) built here from first principles."""
    index = lens.indices(wl)  # index[i] before surface i, index[i + 1] after it
    m = np.eye(2)
    z = 0.0
    for surface, s, reflect in _path(lens, ghost):
        zv = lens.vertex_z[surface]
        m = np.array([[1.0, abs(zv - z)], [0.0, 1.0]]) @ m
        z = zv
        c = lens.surfaces[surface].curvature
        if reflect:
            m = np.array([[1.0, 0.0], [2 * s * c, 1.0]]) @ m
        else:
            n1, n2 = (index[surface], index[surface + 1]) if s > 0 else \
                (index[surface + 1], index[surface])
            # tangential direction component is conserved: n1 (dx1 + s c x) = n2 (dx2 + s c x)
            m = np.array([[1.0, 0.0], [s * c * (n1 - n2) / n2, n1 / n2]]) @ m
    return np.array([[1.0, lens.sensor_z - z], [0.0, 1.0]]) @ m


def macleod(n0, layers, n_sub, wavelength, theta0):
    """(rs, rp, Ts, Tp) by the characteristic-matrix method, for real angles in every medium."""
    sin0 = n0 * np.sin(theta0)
    out = []
    for pol in "sp":
        def eta(n, pol=pol):
            cos = np.sqrt(1.0 - (sin0 / n) ** 2 + 0j)
            return n * cos if pol == "s" else n / cos
        m11 = np.ones_like(theta0, dtype=complex)
        m12 = np.zeros_like(m11)
        m21 = np.zeros_like(m11)
        m22 = np.ones_like(m11)
        for n, d in layers:
            cos = np.sqrt(1.0 - (sin0 / n) ** 2 + 0j)
            delta = 2.0 * np.pi * n * d * cos / wavelength
            e = eta(n)
            a11, a12 = np.cos(delta), 1j * np.sin(delta) / e
            a21, a22 = 1j * e * np.sin(delta), np.cos(delta)
            m11, m12, m21, m22 = (m11 * a11 + m12 * a21, m11 * a12 + m12 * a22,
                                  m21 * a11 + m22 * a21, m21 * a12 + m22 * a22)
        es, e0 = eta(n_sub), eta(n0)
        b = m11 + m12 * es
        c = m21 + m22 * es
        r = (e0 * b - c) / (e0 * b + c)
        t = 4.0 * e0.real * es.real / np.abs(e0 * b + c) ** 2
        out += [r, t]
    rs, ts, rp, tp = out
    return rs, rp, ts, tp
