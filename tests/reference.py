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
