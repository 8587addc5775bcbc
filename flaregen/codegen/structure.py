"""The monomials a compiled unit is built from: a kernel's own terms, or every term its
outputs' symmetry allows when those are nearly all of them.

Takes a PolySystem; returns one exponent table per output. Kernels of one shape share a unit
(``emit``), so a render's Taylor kernels, whose outputs have all but a few of the terms mirror
symmetry allows (a front rim's squared radius has 6 of 25), compile as a few units instead of
one per small difference; a kernel's block then holds zeros for the terms it lacks. Pruned
kernels, with far fewer terms, keep their own (the point of pruning is the terms it drops).
"""

from __future__ import annotations

import numpy as np

from ..poly.basis import monomial_exponents
from ..poly.system import PolySystem

__all__ = ["DENSE_SHARE", "unit_exponents"]

# A kernel with at least this share of its symmetric terms is built as all of them.
DENSE_SHARE = 0.8


def _symmetric(system: PolySystem, k: int, every: np.ndarray,
               top: int) -> np.ndarray | None:
    """Every monomial of output k's degree that its parity allows, or None (no known role)."""
    spec = system.roles[k]
    names = system.inputs
    if spec is None or not {"x", "y", "dx", "dy"} <= set(names):
        return None
    own = system.exponents[k]
    degree = int(own.sum(axis=1).max()) if len(own) else 0
    degree = max(degree, top - (1 if spec.role.value == "jacobian" else 0))
    ix, iy, idx, idy = (names.index(n) for n in ("x", "y", "dx", "dy"))
    odd_x, odd_y = spec.parity
    keep = ((every[:, ix] + every[:, idx]) % 2 == odd_x) & (
        (every[:, iy] + every[:, idy]) % 2 == odd_y) & (every.sum(axis=1) <= degree)
    allowed = every[keep]
    rows = {tuple(r) for r in allowed.tolist()}
    if not all(tuple(r) in rows for r in own.tolist()):
        return None  # a term symmetry forbids: keep the kernel's own
    return allowed


def unit_exponents(system: PolySystem) -> tuple[np.ndarray, ...]:
    """The exponent tables of the unit that evaluates ``system`` (see the module
    docstring)."""
    top = system.degree  # (a property that visits every output: computed once)
    every = monomial_exponents(system.n_inputs, top)
    dense = [_symmetric(system, k, every, top) for k in range(system.n_outputs)]
    if any(d is None for d in dense):
        return system.exponents
    if system.terms < DENSE_SHARE * sum(len(d) for d in dense):
        return system.exponents
    return tuple(dense)
