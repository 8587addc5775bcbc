"""The invariant form: which outputs it evaluates in the rotation invariants, that its basis
reproduces the system, and that it falls back to Horner wherever the symmetry does not hold."""

from __future__ import annotations

import numpy as np
import pytest

import flaregen as fg
from flaregen.build import build
from flaregen.codegen import generate, lower
from flaregen.codegen.invariant import basis_coefficients, layout
from flaregen.kernels import lens_kernels
from flaregen.poly import PolySystem, ghost_system


@pytest.fixture(scope="module")
def ghost3(doublet):
    return ghost_system(doublet, (2, 0), 3)


def _expanded(system: PolySystem, plan, values) -> dict:
    """{(output, exponents): coefficient} of the plan's groups, expanded by sympy."""
    import sympy

    x, y, dx, dy = sympy.symbols("x y dx dy")
    s = (x * x + y * y, x * dx + y * dy, dx * dx + dy * dy)
    gens = ((x, y), (dx, dy))
    out = {}
    for group, coefs in zip(plan.groups, values, strict=True):
        for c, k in enumerate(group.outputs):
            poly = 0
            for (gen, exps), coef in zip(group.basis, coefs, strict=True):
                term = coef * s[0] ** exps[0] * s[1] ** exps[1] * s[2] ** exps[2]
                poly += term * (gens[gen][c] if gen >= 0 else 1)
            for monom, coef in sympy.Poly(sympy.expand(poly), x, y, dx, dy).terms():
                out[k, monom] = float(coef)
    return out


def test_a_ghost_is_two_vectors_of_the_invariants(ghost3):
    plan = layout(ghost3, "float32")
    assert [g.outputs for g in plan.groups] == [(0, 1), (2, 3)] and plan.horner == ()
    # A and B of degree 1 in (s1, s2, s3): 4 coefficients each, for 24 terms per pair
    assert [len(g.basis) for g in plan.groups] == [8, 8]
    values = basis_coefficients(ghost3, plan, ghost3.exponents, ghost3.coefficients)
    expanded = _expanded(ghost3, plan, values)
    for k in range(4):
        for row, coef in zip(ghost3.exponents[k].tolist(), ghost3.coefficients[k], strict=True):
            assert expanded.pop((k, tuple(row))) == pytest.approx(coef, rel=1e-9, abs=1e-15)
    assert not any(abs(c) > 1e-12 for c in expanded.values())  # no term the system lacks


def test_far_fewer_operations_than_terms(ghost3):
    cost = lower(ghost3, "invariant").cost
    assert cost.muls + cost.fmas + cost.adds < 0.6 * ghost3.terms


def test_asymmetry_and_other_systems_fall_back_to_horner(ghost3):
    coefs = [c.copy() for c in ghost3.coefficients]
    coefs[2][0] *= 1.001  # one term of dx off by 0.1 %
    broken = ghost3.with_terms(ghost3.exponents, coefs, "perturbed")
    plan = layout(broken, "float32")
    assert [g.outputs for g in plan.groups] == [(0, 1)] and plan.horner == (2, 3)
    plain = PolySystem.from_terms(("a", "b"), {"f": [(1.0, (1, 0)), (2.0, (0, 2))]})
    assert layout(plain, "float32").groups == ()
    assert lower(plain, "invariant").statements == lower(plain, "horner").statements


def test_float64_groups_exactly_symmetric_coefficients_and_refuses_a_float64_flaw():
    """A Taylor system of a rotationally symmetric lens is symmetric to float64's rounding
    even at degree 7 (the projection's refinement finds it), so both dtypes group it; a
    flaw of 1e-9 of one term's size, far below float32's rounding and far above float64's,
    is grouped in float32 and refused in float64."""
    ghost7 = ghost_system(fg.load_lens("doublet"), (2, 0), 7)
    assert len(layout(ghost7, "float32").groups) == 2
    assert len(layout(ghost7, "float64").groups) == 2
    x_out = ghost7.coefficients[0].copy()
    linear_in_y = [i for i, e in enumerate(ghost7.exponents[0])
                   if tuple(e[:4]) == (0, 1, 0, 0) and not e[4:].any()]
    if linear_in_y:  # x_out may not hold a y term: then add one
        x_out[linear_in_y[0]] += 1e-9 * np.abs(x_out).max()
        exponents = ghost7.exponents
    else:
        term = np.zeros((1, ghost7.n_inputs), dtype=np.int64)
        term[0, 1] = 1
        exponents = (np.vstack([ghost7.exponents[0], term]), *ghost7.exponents[1:])
        x_out = np.append(x_out, 1e-9 * np.abs(x_out).max())
    flawed = PolySystem(ghost7.inputs, ghost7.outputs, exponents,
                        (x_out, *ghost7.coefficients[1:]), ghost7.input_offset,
                        ghost7.input_scale, ghost7.info, ghost7.roles)
    assert {g.outputs for g in layout(flawed, "float32").groups} == {(0, 1), (2, 3)}
    assert {g.outputs for g in layout(flawed, "float64").groups} == {(2, 3)}


def test_render_kernels_group_vectors_and_radii_and_keep_the_jacobian():
    lens = fg.load_lens("cooke-triplet")
    kernels = lens_kernels(lens, degree=3, wavelengths=2, primary=False, ghosts=[(1, 0)],
                           jacobian=True)
    (name, system), *_ = kernels.items()
    plan = layout(system, "float32")
    roles = [r.role.value for r in system.roles]
    grouped = {roles[k] for g in plan.groups for k in g.outputs}
    assert {"x", "y", "dx", "dy", "stop_x", "stop_y", "rim_r2"} <= grouped
    assert {roles[k] for k in plan.horner} == {"jacobian"}
    sources = generate(kernels, form="invariant")
    assert len(sources.units) == 1  # the wavelengths share the unit and its layout
    module = build(sources)
    x = np.random.default_rng(3).uniform(-0.3, 0.3, (500, 4)) * [8, 8, 0.3, 0.3]
    for name, system in kernels.items():
        got = module.evaluate(name, x).astype(np.float64)
        want = system.evaluate(x.astype(np.float32).astype(np.float64))
        scale = np.abs(want).max(axis=0) + 1e-12
        assert np.all(np.abs(got - want) <= 1e-5 * scale), name
