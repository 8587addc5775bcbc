"""Independent reference computations used by several tests."""

from __future__ import annotations

import math

import numpy as np

import flaregen as fg


def light_direction(theta_x_deg: float, theta_y_deg: float) -> np.ndarray:
    """The unit direction (tan theta_x, tan theta_y, 1) / norm of a light at field angles."""
    d = np.array([math.tan(math.radians(theta_x_deg)), math.tan(math.radians(theta_y_deg)), 1.0])
    return d / np.linalg.norm(d)


def front_aperture_extent(lens, direction) -> float:
    """Radius of a disc on z = 0 holding every ray of unit ``direction`` that crosses the
    front surface inside its semi-aperture.

    Derived here from the front surface alone (no flaregen domain code): a ray meets the
    sphere at most |sag| of the rim from z = 0, so within the semi-aperture plus
    |sag| tan(theta) of the axis; one more millimetre of margin."""
    front = lens.surfaces[0]
    rim, radius = front.semi_aperture, front.radius
    sag = 0.0 if math.isinf(radius) else abs(radius) - math.sqrt(radius**2 - rim**2)
    return rim + sag * math.hypot(direction[0], direction[1]) / direction[2] + 1.0


def front_aperture_rays(lens, direction, n: int, rng) -> tuple[np.ndarray, float]:
    """``n`` rays of one unit ``direction`` on z = 0, uniform over the disc of
    :func:`front_aperture_extent`, and that disc's area (mm^2)."""
    extent = front_aperture_extent(lens, direction)
    r = extent * np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    rays = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, direction[0]),
                            np.full(n, direction[1])])
    return rays, math.pi * extent**2


def landing_area(lens, ghost, direction, wavelength_nm: float, half_width: float,
                 half_height: float, side: int = 500, seed: int = 0) -> float:
    """Brute force: the area (mm^2) of the entrance plane whose rays of unit ``direction``
    the exact tracer carries through every rim and the stop onto the image rectangle
    |x| <= half_width, |y| <= half_height, by a jittered ``side`` x ``side`` grid over the
    square around the whole front aperture (stratified: error far below plain Monte Carlo)."""
    extent = front_aperture_extent(lens, direction)
    h = 2.0 * extent / side
    rng = np.random.default_rng(seed)
    centres = (np.arange(side) + 0.5) * h - extent
    x, y = (g.ravel() + rng.uniform(-h / 2, h / 2, side * side)
            for g in np.meshgrid(centres, centres))
    rays = np.column_stack([x, y, np.full(x.size, direction[0]), np.full(x.size, direction[1])])
    res = fg.trace(lens, rays, wavelength_nm, ghost=ghost)
    lands = res.valid & (np.abs(res.rays[:, 0]) <= half_width) & (
        np.abs(res.rays[:, 1]) <= half_height)
    return float(lands.sum()) * h * h


def reference_power(lens, ghost, fstop: float, light, width: int, height: int,
                    side: int = 700) -> float:
    """The power that reaches a ``width`` x ``height`` image of the sensor's pixel pitch by
    brute force at 550 nm: landing area over the full aperture's area, times cos(theta), the
    normal-incidence Fresnel product and the light's spectrum (the power convention:
    intensity x cos(theta) enters the lens file's entrance disc)."""
    from flaregen.lens.adjust import with_fstop
    from flaregen.render.spectrum import channel_weights, rgb_to_spectra

    d = light_direction(light.theta_x_deg, light.theta_y_deg)
    pixel = lens.sensor.width_mm / width
    area = landing_area(with_fstop(lens, fstop), ghost, d, 550.0, width * pixel / 2,
                        height * pixel / 2, side)
    weights = channel_weights([550.0])
    spectrum = rgb_to_spectra([[light.intensity] * 3], weights)[0, 0]
    return (spectrum * weights[0].sum() * d[2] * float(fg.path_transmission(lens, ghost, 550.0))
            * area / (math.pi * lens.entrance_radius**2))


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
