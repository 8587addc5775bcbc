"""The exact tracer against independent methods: a hand-solved surface, a meridional
angle-based trace, Snell's and the mirror law at every hit, and the paraxial matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest

import flaregen as fg
from flaregen.trace import Status

from .reference import abcd_matrix


def _lens(surfaces, **extra):
    return fg.lens.lens_from_dict({"name": "t", "surfaces": surfaces, **extra})


def test_single_spherical_surface_solved_by_hand():
    # parallel ray at height h onto a sphere R into glass n (constant index): by hand,
    # sin I = h / R, sin I' = sin I / n, the ray leaves at angle U' = I' - I to the axis
    n, radius, h = 1.5, 40.0, 10.0
    lens = _lens([{"radius": radius, "thickness": 100.0, "medium": {"nd": n, "vd": 120.0},
                   "semi_aperture": 20.0},
                  {"radius": "inf", "thickness": 10.0, "medium": "air", "semi_aperture": 60.0}],
                 sensor={"distance": 10.0})
    wl = 587.561  # the Cauchy glass has index nd exactly at the d line
    result = fg.trace(lens, [[0.0, h, 0.0, 0.0]], wl, return_hits=True)
    i = math.asin(h / radius)
    ip = math.asin(math.sin(i) / n)
    u = ip - i
    z0 = radius - math.sqrt(radius**2 - h**2)
    np.testing.assert_allclose(result.hits[0][0], [0.0, h, z0], atol=1e-12)
    y1 = h + (100.0 - z0) * math.tan(u)
    np.testing.assert_allclose(result.hits[1][0], [0.0, y1, 100.0], atol=1e-10)
    # flat exit: n sin u = sin u_out
    u_out = math.asin(n * math.sin(u))
    expected_y = y1 + 10.0 * math.tan(u_out)
    np.testing.assert_allclose(result.rays[0], [0.0, expected_y, 0.0, math.sin(u_out)],
                               atol=1e-10)


def _meridional_trace(lens, y, u, wl):
    """Independent angle-based meridional trace (sin I = ((C - P) x d) / R)."""
    n = lens.indices(wl)
    z, yy = 0.0, y
    for i, s in enumerate(lens.surfaces):
        zv = lens.vertex_z[i]
        if math.isinf(s.radius):
            yy, z, incidence, phi = yy + (zv - z) * math.tan(u), zv, u, 0.0
        else:
            zc = zv + s.radius
            sin_i = ((zc - z) * math.sin(u) + yy * math.cos(u)) / s.radius
            incidence = math.asin(sin_i)
            phi = u - incidence
            z, yy = zc - s.radius * math.cos(phi), -s.radius * math.sin(phi)
        refracted = math.asin(n[i] / n[i + 1] * math.sin(incidence))
        u = phi + refracted
    return yy + (lens.sensor_z - z) * math.tan(u), math.sin(u)


@pytest.mark.parametrize("name", ["doublet", "double-gauss", "cooke-triplet", "tessar"])
def test_meridional_rays_match_an_angle_based_trace(name):
    lens = fg.load_lens(name)
    rng = np.random.default_rng(1)
    r = lens.entrance_radius * 0.7
    ys = rng.uniform(-r, r, 40)
    us = rng.uniform(-0.5, 0.5, 40) * math.radians(lens.field_angle_deg)
    rays = np.column_stack([np.zeros(40), ys, np.zeros(40), np.sin(us)])
    result = fg.trace(lens, rays, 480.0, clip=False)
    expected = np.array([_meridional_trace(lens, y, u, 480.0) for y, u in zip(ys, us, strict=True)])
    assert result.valid.all()
    np.testing.assert_allclose(result.rays[:, 1], expected[:, 0], atol=1e-9)
    np.testing.assert_allclose(result.rays[:, 3], expected[:, 1], atol=1e-12)
    np.testing.assert_allclose(result.rays[:, [0, 2]], 0.0, atol=1e-15)


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("name,ghost", [("doublet", None), ("doublet", (2, 0)),
                                        ("doublet", (1, 0)), ("double-gauss", (8, 2)),
                                        ("double-gauss", (4, 0, 9, 6))])
def test_snell_and_mirror_law_hold_at_every_hit(name, ghost):
    lens = fg.load_lens(name)
    rng = np.random.default_rng(7)
    n = 3000
    s = lens.field_sine * 0.8
    rays = np.column_stack([rng.uniform(-1, 1, (n, 2)) * lens.entrance_radius * 0.7,
                            rng.uniform(-s, s, (n, 2))])
    wl = 620.0
    res = fg.trace(lens, rays, wl, ghost=ghost, return_hits=True)
    ok = res.valid
    assert ok.sum() > 20
    points = [np.column_stack([rays[ok, :2], np.zeros(ok.sum())])] + [h[ok] for h in res.hits]
    d_first = np.column_stack([rays[ok, 2:], np.sqrt(1 - (rays[ok, 2:] ** 2).sum(1))])
    d_last = res.directions[ok]
    dirs = [d_first] + [_unit(points[k + 1] - points[k]) for k in range(1, len(points) - 1)]
    dirs.append(d_last)
    for k, ev in enumerate(res.events):
        surf = lens.surfaces[ev.surface]
        hit = points[k + 1]
        d_in, d_out = dirs[k], dirs[k + 1]
        assert np.allclose(np.linalg.norm(d_out, axis=1), 1.0)
        assert (np.hypot(hit[:, 0], hit[:, 1]) <= surf.semi_aperture + 1e-12).all()
        if math.isinf(surf.radius):
            normal = np.tile([0.0, 0.0, 1.0], (len(hit), 1))
            np.testing.assert_allclose(hit[:, 2], lens.vertex_z[ev.surface], atol=1e-12)
        else:
            centre = np.array([0.0, 0.0, lens.vertex_z[ev.surface] + surf.radius])
            np.testing.assert_allclose(np.linalg.norm(hit - centre, axis=1), abs(surf.radius),
                                       rtol=1e-12)
            normal = (hit - centre) / abs(surf.radius)
        if ev.reflect:
            mirrored = d_in - 2 * (d_in * normal).sum(1, keepdims=True) * normal
            np.testing.assert_allclose(d_out, mirrored, atol=1e-9)
        else:
            n1 = float(ev.medium_in.index(wl))
            n2 = float(ev.medium_out.index(wl))
            np.testing.assert_allclose(n1 * np.cross(d_in, normal), n2 * np.cross(d_out, normal),
                                       atol=1e-9)


@pytest.mark.parametrize("ghost", [None, (1, 0), (2, 0), (2, 1)])
def test_paraxial_limit_equals_ray_transfer_matrix(doublet, ghost):
    eps = 1e-5
    base = np.zeros((1, 4))
    jac = np.zeros((2, 2))
    for j, col in enumerate((0, 2)):
        plus, minus = base.copy(), base.copy()
        plus[0, col], minus[0, col] = eps, -eps
        out_p = fg.trace(doublet, plus, 550.0, ghost=ghost).rays[0]
        out_m = fg.trace(doublet, minus, 550.0, ghost=ghost).rays[0]
        jac[:, j] = (out_p[[0, 2]] - out_m[[0, 2]]) / (2 * eps)
    np.testing.assert_allclose(jac, abcd_matrix(doublet, ghost, 550.0), rtol=1e-7, atol=1e-10)


def test_invalid_rays_have_a_reason_not_a_silent_nan():
    glass = {"nd": 1.9, "vd": 40.0}
    lens = _lens([{"radius": "inf", "thickness": 10.0, "medium": glass, "semi_aperture": 4.9},
                  {"radius": -5.0, "thickness": 30.0, "medium": "air", "semi_aperture": 4.9}],
                 sensor={"distance": 30.0})
    rays = np.array([[0.5, 0.0, 0.0, 0.0],   # fine
                     [4.5, 0.0, 0.0, 0.0],   # incidence asin(0.9) > asin(1/1.9) inside glass
                     [0.0, 0.0, 0.8, 0.7],   # |(dx, dy)| > 1
                     [4.95, 0.0, 0.0, 0.0]])  # outside the semi-aperture
    res = fg.trace(lens, rays)
    assert list(res.status) == [Status.OK, Status.TIR, Status.BAD_INPUT, Status.CLIPPED]
    assert list(res.valid) == [True, False, False, False]
    assert np.isfinite(res.rays[0]).all() and np.isnan(res.rays[1:]).all()
    missing = fg.trace(lens, [[6.0, 0.0, 0.0, 0.0]], clip=False)
    assert missing.status[0] == Status.MISSED


def test_stop_clips_and_reports_its_crossings(double_gauss):
    rays = np.array([[10.0, 0.0, 0.0, 0.0], [26.0, 0.0, 0.0, 0.0]])
    res = fg.trace(double_gauss, rays)
    assert res.stop_points.shape == (2, 1, 2)
    assert abs(res.stop_points[0, 0, 0]) < double_gauss.surfaces[5].semi_aperture
    assert res.status[1] in (Status.STOPPED, Status.CLIPPED)
    ghost = fg.trace(double_gauss, rays, ghost=(8, 2), clip=False)
    assert ghost.stop_points.shape == (2, 3, 2)  # forward, back, forward again


def test_bad_ray_shape_is_an_input_error(doublet):
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        fg.trace(doublet, np.zeros((3, 5)))
