"""The ``horner`` form: nested multivariate Horner that factors by products of inputs.

Takes a PolySystem; returns a :class:`~flaregen.codegen.builder.Lowered` whose outputs are
each a nest ``f1 * H1 + f2 * H2 + ... + c``: every factor ``f`` is an input or a product of two
inputs (``u_i * u_j``, computed once before the outputs and shared by all of them), ``H`` the
nest of the terms ``f`` divides, divided by it, and the next factor is chosen among the terms
left. Each factor is one that is itself a term of its level where there is one (so the FMA
that applies it brings in that term's coefficient), and among those one that divides the most
terms (ties: lower degree, then input order).

Why products of two inputs: the outputs of a rotationally symmetric lens are odd or even in
(x, dx) and in (y, dy), so their terms step by two degrees. Factoring by one input at a time
leaves levels without a term of their own, each a lone multiplication: a degree-5 ghost took
124 multiplications beside its 156 FMAs, where numba's LLVM, free to reassociate under
``fastmath``, found the squares and took 38. Factoring by the squares and cross products makes
every level a term: one FMA per term plus a few shared products (160 terms: 156 FMAs and 10
multiplications). Nothing relies on the compiler to reassociate (no ``-ffast-math``): the
rounding order is the one printed. :func:`nest` and :class:`Products` also serve the
``invariant`` form (:mod:`flaregen.codegen.invariant`) over its own variables.
"""

from __future__ import annotations

from collections import Counter

from ..poly.system import PolySystem
from . import ir
from .builder import Builder, Lowered, finish, prologue

__all__ = ["Products", "lower_horner", "nest", "terms_of"]

Exps = tuple[int, ...]


def _divisors(m: Exps) -> list[Exps]:
    """The monomials of degree 1 and 2 that divide ``m``."""
    n = len(m)
    out = []
    for i in range(n):
        if not m[i]:
            continue
        unit = [0] * n
        unit[i] = 1
        out.append(tuple(unit))
        for j in range(i, n):
            if m[j] >= (2 if j == i else 1):
                pair = list(unit)
                pair[j] += 1
                out.append(tuple(pair))
    return out


def _divides(f: Exps, m: Exps) -> bool:
    return all(a <= b for a, b in zip(f, m, strict=True))


def _factor(terms: list[tuple[Exps, float]]) -> Exps:
    """The next factor of a level (see the module docstring)."""
    present = {m for m, _ in terms}
    counts = Counter(f for m, _ in terms for f in _divisors(m))
    return max(counts, key=lambda f: (f in present, counts[f], -sum(f), tuple(-e for e in f)))


class Products:
    """The factors' values over ``variables``: a variable, or the product of two, emitted
    once into :attr:`statements` (for the caller to place before their first use)."""

    def __init__(self, b: Builder, variables: list):
        self.b, self.variables = b, variables
        self.made: dict[Exps, ir.Var] = {}
        self.statements: list = []

    def value(self, f: Exps):
        used = [i for i, e in enumerate(f) for _ in range(e)]
        if len(used) == 1:
            return self.variables[used[0]]
        if f not in self.made:
            own, self.b.statements = self.b.statements, self.statements
            self.made[f] = self.b.let(ir.Mul(self.variables[used[0]], self.variables[used[1]]),
                                      prefix="p")
            self.b.statements = own
        return self.made[f]


def nest(b: Builder, terms: list[tuple[Exps, float]], products: Products):
    """The Horner nest of ``terms`` (exponents over the products' variables, coefficient);
    returns its expression (None for no terms). Factors are found level by level; the value
    is ``f1 * H1 + (f2 * H2 + (... + c))``, innermost first."""
    spine = []
    left = terms
    while any(any(m) for m, _ in left):
        varying = [(m, c) for m, c in left if any(m)]
        f = _factor(varying)
        inner = [(tuple(e - d for e, d in zip(m, f, strict=True)), c) for m, c in varying
                 if _divides(f, m)]
        spine.append((f, nest(b, inner, products)))
        left = [(m, c) for m, c in left if not _divides(f, m)]
    acc = None
    for _, c in left:  # canonical systems have one constant term
        coef = b.coef(c)
        acc = coef if acc is None else b.let(ir.Add(acc, coef))
    for f, value in reversed(spine):
        fv = products.value(f)
        acc = b.let(ir.Mul(fv, value) if acc is None else ir.Fma(fv, value, acc))
    return acc


def terms_of(exps, coefs) -> list[tuple[Exps, float]]:
    """(exponent tuple, coefficient) pairs of one output."""
    return [(tuple(int(e) for e in row), c) for row, c in zip(exps, coefs, strict=True)]


def lower_horner(system: PolySystem) -> Lowered:
    """The ``horner`` form of ``system`` (see the module docstring): the inputs, the shared
    products, then the outputs one after another."""
    b = Builder()
    products = Products(b, prologue(b, system))
    head, b.statements = b.statements, []
    for k, (exps, coefs) in enumerate(zip(system.exponents, system.coefficients, strict=True)):
        value = nest(b, terms_of(exps, coefs), products)
        b.statements.append(ir.Out(k, ir.Num(0.0) if value is None else value))
    b.statements = head + products.statements + b.statements
    return finish("horner", b)
