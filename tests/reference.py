"""Independent reference computations used by several tests."""

from __future__ import annotations

import numpy as np

import flaregen as fg


def abcd_matrix(lens, ghost, wl):
    """Paraxial matrix in (x, dx) built here from first principles."""
    m = np.eye(2)
    z = 0.0
    for ev in fg.trace(lens, np.zeros((1, 4)), wl, ghost=ghost, clip=False).events:
        zv = lens.vertex_z[ev.surface]
        m = np.array([[1.0, abs(zv - z)], [0.0, 1.0]]) @ m
        z = zv
        c = lens.surfaces[ev.surface].curvature
        s = ev.direction
        if ev.reflect:
            m = np.array([[1.0, 0.0], [2 * s * c, 1.0]]) @ m
        else:
            n1, n2 = float(ev.medium_in.index(wl)), float(ev.medium_out.index(wl))
            # tangential direction component is conserved: n1 (dx1 + s c x) = n2 (dx2 + s c x)
            m = np.array([[1.0, 0.0], [s * c * (n1 - n2) / n2, n1 / n2]]) @ m
    return np.array([[1.0, lens.sensor_z - z], [0.0, 1.0]]) @ m
