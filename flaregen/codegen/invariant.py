"""The ``invariant`` form: the outputs of a rotationally symmetric lens as polynomials of the
rotation invariants.

A lens symmetric about its axis maps rays equivariantly: turning the entering ray's position
p = (x, y) and direction d = (dx, dy) together about the axis turns the sensor position, the
direction and the stop crossings alike, and leaves squared radii and cosines unchanged. With
mirror symmetry too, every such vector output is ``p A(s) + d B(s)`` and every scalar output
``C(s)``, where ``s = (x^2 + y^2, x dx + y dy, dx^2 + dy^2)`` and A, B, C are polynomials of
s and of the other inputs (the wavelength): the invariant theory of O(2) acting on two
vectors. A degree-5 ghost's sensor position has 80 terms in (x, y); A and B have 10 each, and
both components share them.

Takes a PolySystem and a dtype; :func:`layout` finds the groups of outputs (a vector pair by
roles X/Y, DX/DY, STOP_X/STOP_Y of one stop crossing; a scalar by RIM_R2 or COS_I) whose
coefficients are the expansion of such a basis (generator times invariant monomial) up to the
dtype's rounding: the least-squares basis coefficients, weighted by each monomial's bound over
the input domain, must reproduce the group's coefficients within ``degree * eps`` of the dtype
times the sum of |coefficient * monomial bound| (what evaluating the output rounds anyway).
Other outputs (the Jacobian, outputs without a role, an asymmetric system, a refit) are
evaluated in Horner. :func:`lower_invariant` emits the invariants (6 operations), the Horner
nests of A, B, C over them (:func:`~flaregen.codegen.horner.nest`), and ``x A + dx B`` per
component; :func:`basis_coefficients` projects a kernel's coefficients onto its layout's basis.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache, lru_cache

import numpy as np

from ..outputs import Role
from ..poly.system import PolySystem
from . import ir
from .builder import Builder, Lowered, finish, prologue
from .horner import Products, nest, terms_of

__all__ = ["Group", "Layout", "basis_coefficients", "layout", "lower_invariant"]

Exps = tuple[int, ...]
AXES = ("x", "y", "dx", "dy")
_PAIRS = ((Role.X, Role.Y), (Role.DX, Role.DY), (Role.STOP_X, Role.STOP_Y))
_SCALARS = (Role.RIM_R2, Role.COS_I)


@dataclass(frozen=True)
class Group:
    """Outputs ``(kx, ky)`` of a vector or ``(k,)`` of a scalar, and their basis: per element
    its generator (0: p, 1: d; -1 for a scalar) and exponents over the invariant variables
    (s1, s2, s3, then the system's other inputs)."""

    outputs: tuple[int, ...]
    basis: tuple[tuple[int, Exps], ...]


@dataclass(frozen=True)
class Layout:
    """How a unit evaluates a system: ``groups`` in the invariants, ``horner`` the outputs
    evaluated in Horner; ``axes`` the input indices of x, y, dx, dy, ``extra`` the others."""

    groups: tuple[Group, ...]
    horner: tuple[int, ...]
    axes: tuple[int, ...] = ()
    extra: tuple[int, ...] = ()

    def key(self) -> list:
        """The layout as JSON data (for the unit's cache key)."""
        return [[list(g.outputs), [[gen, list(e)] for gen, e in g.basis]] for g in self.groups]


def _axes(system: PolySystem) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """The indices of x, y, dx, dy and of the other inputs, when the normalisation keeps the
    symmetry (no offset on the four, one scale for x and y, one for dx and dy)."""
    if not set(AXES) <= set(system.inputs):
        return None
    ix, iy, idx, idy = (system.inputs.index(a) for a in AXES)
    off, scale = system.input_offset, system.input_scale
    if any(off[i] != 0.0 for i in (ix, iy, idx, idy)) or scale[ix] != scale[iy] or (
            scale[idx] != scale[idy]):
        return None
    extra = tuple(i for i in range(system.n_inputs) if i not in (ix, iy, idx, idy))
    return (ix, iy, idx, idy), extra


def _candidates(system: PolySystem) -> list[tuple[int, ...]]:
    """Output groups the roles make: vector pairs, then scalars, in output order."""
    roles = [None if r is None else (r.role, r.index) for r in system.roles]
    out = []
    for k, r in enumerate(roles):
        if r is None:
            continue
        for first, second in _PAIRS:
            if r[0] is first and (second, r[1]) in roles:
                out.append((k, roles.index((second, r[1]))))
        if r[0] in _SCALARS:
            out.append((k,))
    return out


@cache
def _invariant_power(n: int, axes: tuple[int, ...], exps: Exps) -> tuple:
    """s1^a s2^b s3^c (times nothing else) as ((input exponents, coefficient), ...)."""
    ix, iy, idx, idy = axes

    def mono(*pairs) -> Exps:
        e = [0] * n
        for i in pairs:
            e[i] += 1
        return tuple(e)

    factors = ({mono(ix, ix): 1.0, mono(iy, iy): 1.0}, {mono(ix, idx): 1.0, mono(iy, idy): 1.0},
               {mono(idx, idx): 1.0, mono(idy, idy): 1.0})
    poly = {(0,) * n: 1.0}
    for factor, count in zip(factors, exps, strict=True):
        for _ in range(count):
            nxt: dict = {}
            for e1, c1 in poly.items():
                for e2, c2 in factor.items():
                    e = tuple(a + b for a, b in zip(e1, e2, strict=True))
                    nxt[e] = nxt.get(e, 0.0) + c1 * c2
            poly = nxt
    return tuple(poly.items())


def _expansion(n: int, axes, extra, gen: int, exps: Exps, component: int) -> tuple:
    """The input monomials of basis element (gen, exps) in one component of its group."""
    shift = [0] * n
    if gen >= 0:
        shift[axes[2 * gen + component]] += 1
    for i, e in zip(extra, exps[3:], strict=True):
        shift[i] += e
    return tuple((tuple(a + b for a, b in zip(m, shift, strict=True)), c)
                 for m, c in _invariant_power(n, tuple(axes), tuple(exps[:3])))


def _basis(tables, n: int, axes, extra) -> tuple[tuple[int, Exps], ...]:
    """Every basis element of a group (``tables``: its outputs' exponent tables) whose
    expansion lies in the outputs' terms."""
    have = [set(map(tuple, t.tolist())) for t in tables]
    top = max((int(t.sum(axis=1).max()) for t in tables if len(t)), default=0)
    gens = (0, 1) if len(tables) == 2 else (-1,)
    out = []
    for gen in gens:
        room = top - (1 if gen >= 0 else 0)
        for exps in itertools.product(range(room + 1), repeat=3 + len(extra)):
            if 2 * sum(exps[:3]) + sum(exps[3:]) > room:
                continue
            if all(all(m in have[c] for m, _ in _expansion(n, axes, extra, gen, exps, c))
                   for c in range(len(tables))):
                out.append((gen, exps))
    return tuple(out)


@dataclass(frozen=True)
class _Projection:
    """A group's basis, expansion (rows: its terms, outputs concatenated; columns: the basis),
    the terms' bounds over the domain and the weighted least-squares solver: the basis
    coefficients of term coefficients t are ``solver @ t``."""

    basis: tuple[tuple[int, Exps], ...]
    matrix: np.ndarray
    weights: np.ndarray
    solver: np.ndarray

    def solve(self, coefs: np.ndarray) -> tuple[np.ndarray, float]:
        """The basis coefficients of ``coefs`` and the relative weighted residual
        sum |r| M / sum |c| M. Two steps of iterative refinement follow the pseudo-inverse:
        the weighted expansion's condition number reaches 2e10 at degree 5 and 3e14 at
        degree 7, where the plain solve leaves residuals of 1e-10 and 2e-7 that are its own
        rounding (refined: below 1e-16; without them float64 kernels never qualified)."""
        solution = self.solver @ coefs
        for _ in range(2):
            solution = solution + self.solver @ (coefs - self.matrix @ solution)
        scale = np.sum(np.abs(coefs) * self.weights)
        residual = np.abs(self.matrix @ solution - coefs) @ self.weights
        return solution, (residual / scale if scale > 0 else 0.0)


@lru_cache(maxsize=1024)
def _projection_of(key: tuple, n: int, axes, extra, bounds: tuple) -> _Projection:
    tables = [np.frombuffer(data, dtype=np.int64).reshape(-1, n) for data in key]
    basis = _basis(tables, n, axes, extra)
    rows, at = {}, 0
    for c, table in enumerate(tables):
        for m in map(tuple, table.tolist()):
            rows[c, m] = at
            at += 1
    matrix = np.zeros((at, len(basis)))
    for j, (gen, exps) in enumerate(basis):
        for c in range(len(tables)):
            for m, coef in _expansion(n, axes, extra, gen, exps, c):
                matrix[rows[c, m], j] += coef
    weights = np.prod(np.asarray(bounds)[None, :] ** np.concatenate(tables), axis=1)
    solver = (np.linalg.pinv(matrix * weights[:, None]) * weights[None, :] if basis
              else np.zeros((0, at)))
    return _Projection(basis, matrix, weights, solver)


def _projection(exponents, outputs, n: int, axes, extra, bounds) -> _Projection:
    """The (cached) projection of the group ``outputs`` of a structure."""
    key = tuple(np.ascontiguousarray(exponents[k], dtype=np.int64).tobytes() for k in outputs)
    return _projection_of(key, n, tuple(axes), tuple(extra), tuple(map(float, bounds)))


def _bounds(system: PolySystem) -> np.ndarray:
    from .checks import normalised_bounds

    found = normalised_bounds(system, None)
    return (np.ones(system.n_inputs) if found is None
            else np.maximum(np.asarray(found, dtype=float), 1e-30))


def layout(system: PolySystem, dtype: str, exponents=None, coefficients=None) -> Layout:
    """The groups of ``system`` evaluated in the invariants (see the module docstring);
    ``exponents`` and ``coefficients`` per output: the unit's terms (with zeros for terms
    the system lacks), by default the system's own."""
    exponents = system.exponents if exponents is None else exponents
    coefficients = system.coefficients if coefficients is None else coefficients
    found = _axes(system)
    if found is None:
        return Layout((), tuple(range(system.n_outputs)))
    axes, extra = found
    bounds = _bounds(system)
    eps = float(np.finfo(dtype).eps)
    groups = []
    for outputs in _candidates(system):
        projection = _projection(exponents, outputs, system.n_inputs, axes, extra, bounds)
        if not projection.basis:
            continue
        degree = max(int(exponents[k].sum(axis=1).max()) for k in outputs)
        coefs = np.concatenate([coefficients[k] for k in outputs])
        if projection.solve(coefs)[1] <= max(degree, 1) * eps:
            groups.append(Group(outputs, projection.basis))
    taken = {k for g in groups for k in g.outputs}
    return Layout(tuple(groups), tuple(k for k in range(system.n_outputs) if k not in taken),
                  axes, extra)


def basis_coefficients(system: PolySystem, plan: Layout, exponents,
                       coefficients) -> list[np.ndarray]:
    """Per group of ``plan``, the basis coefficients of ``system`` on the unit's terms."""
    bounds = _bounds(system)
    out = []
    for g in plan.groups:
        projection = _projection(exponents, g.outputs, system.n_inputs, plan.axes, plan.extra,
                                 bounds)
        out.append(projection.solve(np.concatenate([coefficients[k] for k in g.outputs]))[0])
    return out


def lower_invariant(system: PolySystem, plan: Layout, basis_values) -> Lowered:
    """The ``invariant`` form of ``system`` under ``plan``: ``basis_values[i][j]`` is the
    coefficient of group i's basis element j (the unit lowering passes slot numbers)."""
    b = Builder()
    u = prologue(b, system)
    head, b.statements = b.statements, []
    direct = Products(b, u)
    if plan.groups:
        ix, iy, idx, idy = (u[i] for i in plan.axes)
        b.statements = head  # s1, s2, s3 as x*x + y*y etc., before everything that uses them
        s = [b.let(ir.Fma(p, q, b.let(ir.Mul(p2, q2), prefix="s")), prefix="s")
             for p, q, p2, q2 in ((iy, iy, ix, ix), (iy, idy, ix, idx), (idy, idy, idx, idx))]
        b.statements = []
        invariants = Products(b, [*s, *(u[i] for i in plan.extra)])
        axis_values = ((ix, iy), (idx, idy))
        for group, values in zip(plan.groups, basis_values, strict=True):
            polys = {}
            for gen in sorted({gen for gen, _ in group.basis}):
                terms = [(e, v) for (g, e), v in zip(group.basis, values, strict=True)
                         if g == gen]
                polys[gen] = nest(b, terms, invariants)
            for c, k in enumerate(group.outputs):
                if -1 in polys:
                    b.statements.append(ir.Out(k, polys[-1]))
                    continue
                parts = [(axis_values[gen][c], poly) for gen, poly in polys.items()]
                value = b.let(ir.Mul(*parts[-1]))
                for axis, poly in reversed(parts[:-1]):
                    value = b.let(ir.Fma(axis, poly, value))
                b.statements.append(ir.Out(k, value))
        head += invariants.statements
    for k in plan.horner:
        value = nest(b, terms_of(system.exponents[k], system.coefficients[k]), direct)
        b.statements.append(ir.Out(k, ir.Num(0.0) if value is None else value))
    b.statements = head + direct.statements + b.statements
    return finish("invariant", b)
