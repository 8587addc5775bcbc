"""Truncated polynomial algebra and ghost transfer systems: algebra against sympy, degree-1
parts against the paraxial matrices, Taylor error against the exact tracer."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import sympy

import flaregen as fg
from flaregen import raymath
from flaregen.accuracy import measure_accuracy
from flaregen.poly import TPS, PolySystem, basis, compose, ghost_system, variables
from flaregen.poly.basis import monomial_exponents

from .reference import abcd_matrix


def _random_tps(b, rng, constant=None):
    c = rng.normal(size=b.size)
    if constant is not None:
        c[0] = constant
    return TPS(b, c)


def _to_sympy(t: TPS, syms):
    return sum(float(c) * sympy.Mul(*[s**int(e) for s, e in zip(syms, row, strict=True)])
               for c, row in zip(t.coeffs, t.basis.exponents, strict=True))


def _truncate_sympy(expr, syms, degree):
    poly = sympy.Poly(sympy.expand(expr), *syms)
    return sum(c * sympy.Mul(*[s**e for s, e in zip(syms, m, strict=True)])
               for m, c in poly.terms() if sum(m) <= degree)


def _coeffs_of(expr, syms, b):
    poly = sympy.Poly(sympy.expand(expr), *syms)
    out = np.zeros(b.size)
    for m, c in poly.terms():
        out[b.index_of(m)] = float(c)
    return out


def test_basis_sizes_and_order():
    assert basis(6, 11).size == math.comb(17, 6)
    assert len(basis(6, 11).mul_k) == math.comb(23, 12)
    assert [tuple(r) for r in monomial_exponents(2, 2)] == [(0, 0), (1, 0), (0, 1), (2, 0),
                                                            (1, 1), (0, 2)]


@pytest.mark.parametrize("nvars,degree", [(3, 4), pytest.param(4, 5, marks=pytest.mark.slow),
                                          (6, 3)])
def test_product_matches_sympy_truncated(nvars, degree):
    b = basis(nvars, degree)
    rng = np.random.default_rng(nvars)
    p, q = _random_tps(b, rng), _random_tps(b, rng)
    syms = sympy.symbols(f"v0:{nvars}")
    want = _truncate_sympy(_to_sympy(p, syms) * _to_sympy(q, syms), syms, degree)
    np.testing.assert_allclose((p * q).coeffs, _coeffs_of(want, syms, b), rtol=1e-12,
                               atol=1e-12)


def test_sqrt_reciprocal_and_derivative():
    b = basis(4, 6)
    rng = np.random.default_rng(3)
    p = _random_tps(b, rng, constant=2.5)
    np.testing.assert_allclose((p.sqrt() * p.sqrt()).coeffs, p.coeffs, atol=1e-10)
    one = p * p.reciprocal()
    np.testing.assert_allclose(one.coeffs, TPS.constant(b, 1.0).coeffs, atol=1e-10)
    np.testing.assert_allclose((p / p).coeffs, one.coeffs, atol=1e-12)
    syms = sympy.symbols("v0:4")
    dp = sympy.diff(_to_sympy(p, syms), syms[2])
    np.testing.assert_allclose(p.derivative(2).coeffs, _coeffs_of(dp, syms, b), atol=1e-12)
    with pytest.raises(ValueError):
        (p - 2.5).sqrt()


def test_evaluation_matches_direct_sum():
    b = basis(5, 4)
    rng = np.random.default_rng(5)
    p = _random_tps(b, rng)
    pts = rng.normal(size=(50, 5))
    direct = np.array([sum(c * np.prod(pt**row) for c, row in zip(p.coeffs, b.exponents,
                                                                 strict=True)) for pt in pts])
    np.testing.assert_allclose(p(pts), direct, rtol=1e-12)


def test_composition_is_associative_to_rounding():
    degree = 5
    b = basis(4, degree)
    rng = np.random.default_rng(11)
    maps = [[_random_tps(b, rng, constant=0.0) for _ in range(4)] for _ in range(3)]
    f, g, h = maps
    left = compose(compose(f, g), h)
    right = compose(f, compose(g, h))
    for a, c in zip(left, right, strict=True):
        np.testing.assert_allclose(a.coeffs, c.coeffs, rtol=1e-10, atol=1e-10)
    # and composing with the identity changes nothing
    ident = variables(4, degree)
    for a, c in zip(compose(f, ident), f, strict=True):
        np.testing.assert_allclose(a.coeffs, c.coeffs, atol=1e-14)


def test_single_spherical_refraction_matches_sympy_series():
    """Run the tracer's ray equations on TPS and compare with sympy.series of the exact
    angle-based formula for a meridional ray (height y, direction sine v on z = 0)."""
    radius, n1, n2, degree = 30.0, 1.0, 1.6, 5
    c = 1.0 / radius
    _, y_t, _, v_t = variables(4, degree)
    zero = y_t * 0.0
    dz = raymath.sqrt(1.0 - v_t * v_t)
    t, _ = raymath.intersect(zero, y_t, zero, zero, v_t, dz, c, 1.0)
    qy, qz = y_t + t * v_t, t * dz
    nx, ny, nz = raymath.normal(zero, qy, qz, c)
    cos_i = -(ny * v_t + nz * dz)
    (_, v_out, _), _ = raymath.refract(zero, v_t, dz, nx, ny, nz, cos_i, n1 / n2)

    # angle-based exact formulas (sin U = v), written with square roots for sympy.series
    s, y, v = sympy.symbols("s y v", real=True)
    sin_u, cos_u = s * v, sympy.sqrt(1 - s**2 * v**2)
    sin_i = (radius * sin_u + s * y * cos_u) / radius      # sin I = ((C - P) x d) / R
    cos_i_exact = sympy.sqrt(1 - sin_i**2)
    sin_phi = sin_u * cos_i_exact - cos_u * sin_i           # phi = U - I
    cos_phi = cos_u * cos_i_exact + sin_u * sin_i
    sin_r = sympy.Rational(10, 16) * sin_i                  # n1 sin I = n2 sin I'
    cos_r = sympy.sqrt(1 - sin_r**2)
    exact_y = -radius * sin_phi
    exact_v = sin_phi * cos_r + cos_phi * sin_r             # sin(phi + I')
    b = y_t.basis
    for tps, expr in ((qy, exact_y), (v_out, exact_v)):
        series = sympy.series(expr, s, 0, degree + 1).removeO().subs(s, 1)
        want = _coeffs_of(series, (sympy.Symbol("x"), y, sympy.Symbol("dx"), v), b)
        np.testing.assert_allclose(tps.coeffs, want, rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("name,ghost", [("doublet", None), ("doublet", (2, 0)),
                                        ("doublet", (2, 1)), ("double-gauss", None),
                                        ("double-gauss", (8, 2)), ("double-gauss", (4, 0, 9, 6))])
def test_degree_one_part_is_the_paraxial_matrix(name, ghost):
    lens = fg.load_lens(name)
    system = ghost_system(lens, ghost, degree=3, wavelength_nm=600.0)
    m = abcd_matrix(lens, ghost, 600.0)
    lin = {}
    for out in ("x", "dx", "y", "dy"):
        lin[out] = {e: c for c, e in system.output_terms(out) if sum(e) == 1}
    assert lin["x"][(1, 0, 0, 0)] == pytest.approx(m[0, 0], rel=1e-12, abs=1e-14)
    assert lin["x"][(0, 0, 1, 0)] == pytest.approx(m[0, 1], rel=1e-12)
    assert lin["dx"][(1, 0, 0, 0)] == pytest.approx(m[1, 0], rel=1e-12, abs=1e-14)
    assert lin["dx"][(0, 0, 1, 0)] == pytest.approx(m[1, 1], rel=1e-12)
    assert lin["y"][(0, 1, 0, 0)] == pytest.approx(m[0, 0], rel=1e-12, abs=1e-14)
    assert lin["dy"][(0, 0, 0, 1)] == pytest.approx(m[1, 1], rel=1e-12)


@pytest.mark.parametrize("ghost", [None, (1, 0), (2, 0), (2, 1)])
def test_error_falls_with_degree_on_the_doublet(doublet, ghost):
    errors = [measure_accuracy(ghost_system(doublet, ghost, d), samples=3000).max_px
              for d in (1, 3, 5, 7)]
    assert all(a > 3 * b for a, b in itertools.pairwise(errors)), errors


def test_doublet_primary_taylor_errors_near_independent_figures(doublet):
    # an independent computation found about 7 / 1.9 / 0.37 px at degree 3 / 5 / 7
    got = [measure_accuracy(ghost_system(doublet, None, d), samples=20000).max_px
           for d in (3, 5, 7)]
    for value, expected in zip(got, (7.0, 1.9, 0.37), strict=True):
        assert value == pytest.approx(expected, rel=0.15)


@pytest.mark.parametrize("ghost", [None, (2, 0), (4, 0, 9, 6)])
def test_mirror_symmetry_parity(double_gauss, ghost):
    system = ghost_system(double_gauss, ghost, degree=5)
    for k, name in enumerate(system.outputs):
        exps, coefs = system.exponents[k], system.coefficients[k]
        odd_in_x = (exps[:, 0] + exps[:, 2]) % 2 == 1
        odd_in_y = (exps[:, 1] + exps[:, 3]) % 2 == 1
        wanted = (odd_in_x & ~odd_in_y) if name.endswith("x") else (odd_in_y & ~odd_in_x)
        scale = np.abs(coefs).max()
        assert np.all(np.abs(coefs[~wanted]) <= 1e-12 * scale), name
        assert wanted.sum() > 0


def test_degree_nine_spectral_system_is_exact_on_a_small_domain(doublet):
    system = ghost_system(doublet, (2, 0), degree=9, wavelength_nm=None)
    assert system.inputs == ("x", "y", "dx", "dy", "lambda") and system.degree == 9
    rng = np.random.default_rng(2)
    n = 300
    rays = np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-0.005, 0.005, (n, 2))])
    wl = rng.uniform(530.0, 570.0, n)
    exact = fg.trace(doublet, rays, wl, ghost=(2, 0))
    got = system.evaluate(np.column_stack([rays, wl]))
    assert exact.valid.all()
    np.testing.assert_allclose(got[:, :4], exact.rays, atol=1e-9)


def test_stop_outputs_follow_the_tracer(double_gauss):
    system = ghost_system(double_gauss, (8, 2), degree=7)
    assert system.outputs[4:] == ("stop0_x", "stop0_y", "stop1_x", "stop1_y", "stop2_x",
                                  "stop2_y")
    rays = np.array([[0.3, -0.2, 0.001, 0.002], [-0.1, 0.4, -0.003, 0.0]])
    exact = fg.trace(double_gauss, rays, 550.0, ghost=(8, 2))
    got = system.evaluate(rays)
    np.testing.assert_allclose(got[:, 4:].reshape(2, 3, 2), exact.stop_points, atol=1e-9)


def test_polysystem_from_terms_evaluate_and_sympy():
    system = PolySystem.from_terms(("a", "b"), {
        "f": [(2.0, (1, 0)), (-0.5, (0, 2)), (1.0, (1, 0))],
        "g": [(3.0, (0, 0)), (0.0, (1, 1))],
    }, input_offset=(1.0, 0.0), input_scale=(2.0, 1.0))
    assert system.terms == 3 and system.terms_per_output == (2, 1) and system.degree == 2
    x = np.array([[3.0, 2.0], [1.0, -1.0]])
    u = (x[:, 0] - 1.0) / 2.0
    want_f = 3.0 * u - 0.5 * x[:, 1] ** 2
    np.testing.assert_allclose(system.evaluate(x), np.column_stack([want_f, [3.0, 3.0]]))
    a, b = sympy.symbols("a b", real=True)
    f_expr = system.to_sympy()[0]
    assert float(f_expr.subs({a: 3.0, b: 2.0})) == pytest.approx(want_f[0])
    with pytest.raises(ValueError):
        system.exponents[0][0, 0] = 5
    with pytest.raises(ValueError, match="exponent"):
        PolySystem.from_terms(("a",), {"f": [(1.0, (1, 2))]})
