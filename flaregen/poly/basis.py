"""Monomial bases of truncated polynomials and their precomputed multiplication tables.

A :class:`Basis` for ``nvars`` variables and total degree ``degree`` lists every exponent
vector with sum <= degree in graded order (by total degree, then lexicographically with the
first variable's exponent highest: 1, x, y, ..., x^2, x y, ...). It stores, once per (nvars,
degree) and cached for the process:

- ``exponents`` (M, nvars) and ``degrees`` (M,);
- the multiplication table: index triples (i, j, k) with monomial_i * monomial_j =
  monomial_k, for every pair whose degrees sum to <= degree. A truncated product is then one
  ``bincount`` over the table. Its size is C(degree + 2 nvars, 2 nvars): 6,435 pairs for
  4 variables at degree 7, 19,448 for 5 at degree 7, 1,352,078 for 6 at degree 11;
- ``parent`` / ``parent_var``: each monomial of degree >= 1 as a lower monomial times one
  variable (the chain the ``shared`` code form and composition use);
- the derivative maps per variable.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from math import comb

import numpy as np

__all__ = ["Basis", "basis", "monomial_exponents"]


def monomial_exponents(nvars: int, degree: int) -> np.ndarray:
    """All exponent vectors with total degree <= ``degree``, in graded lexicographic order."""
    rows: list[tuple[int, ...]] = []

    def fill(prefix: tuple[int, ...], remaining: int, left: int) -> None:
        if left == 1:
            rows.append((*prefix, remaining))
            return
        for e in range(remaining, -1, -1):
            fill((*prefix, e), remaining - e, left - 1)

    for d in range(degree + 1):
        if nvars == 0:
            if d == 0:
                rows.append(())
            continue
        fill((), d, nvars)
    return np.array(rows, dtype=np.int64).reshape(len(rows), nvars)


@dataclass(frozen=True, eq=False)
class Basis:
    """Monomials of ``nvars`` variables up to total ``degree`` and their product table."""

    nvars: int
    degree: int
    exponents: np.ndarray
    degrees: np.ndarray
    mul_i: np.ndarray
    mul_j: np.ndarray
    mul_k: np.ndarray
    parent: np.ndarray
    parent_var: np.ndarray

    @property
    def size(self) -> int:
        return len(self.exponents)

    def index_of(self, exponent) -> int:
        """Position of one exponent vector in the basis."""
        return int(self._lookup(np.asarray(exponent, dtype=np.int64)[None, :])[0])

    def _keys(self, exps: np.ndarray) -> np.ndarray:
        radix = (self.degree + 1) ** np.arange(self.nvars, dtype=np.int64)
        return exps @ radix

    @functools.cached_property
    def _sorted(self) -> tuple[np.ndarray, np.ndarray]:
        keys = self._keys(self.exponents)
        order = np.argsort(keys)
        return keys[order], order

    def _lookup(self, exps: np.ndarray) -> np.ndarray:
        if np.any(exps.sum(axis=1) > self.degree) or np.any(exps < 0):
            raise ValueError("exponent outside the basis")
        keys, order = self._sorted
        return order[np.searchsorted(keys, self._keys(exps))]

    def indices_of(self, exps: np.ndarray) -> np.ndarray:
        """Positions of many exponent rows (each of total degree <= ``degree``)."""
        return self._lookup(np.asarray(exps, dtype=np.int64).reshape(-1, self.nvars))

    @functools.cached_property
    def derivative_maps(self) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
        """Per variable v: (source index, target index, factor) of d/dx_v."""
        maps = []
        for v in range(self.nvars):
            src = np.nonzero(self.exponents[:, v] > 0)[0]
            lowered = self.exponents[src].copy()
            lowered[:, v] -= 1
            maps.append((src, self.indices_of(lowered), self.exponents[src, v].astype(float)))
        return tuple(maps)


def _product_table(exps: np.ndarray, degrees: np.ndarray, degree: int, lookup):
    starts = np.searchsorted(degrees, np.arange(degree + 2))
    ii, jj = [], []
    for di in range(degree + 1):
        a = np.arange(starts[di], starts[di + 1])
        for dj in range(degree + 1 - di):
            b = np.arange(starts[dj], starts[dj + 1])
            ii.append(np.repeat(a, len(b)))
            jj.append(np.tile(b, len(a)))
    mi = np.concatenate(ii)
    mj = np.concatenate(jj)
    return mi, mj, lookup(exps[mi] + exps[mj])


@functools.cache
def basis(nvars: int, degree: int) -> Basis:
    """The cached :class:`Basis` of ``nvars`` variables up to total ``degree``."""
    if nvars < 0 or degree < 0:
        raise ValueError(f"need nvars >= 0 and degree >= 0, got {nvars}, {degree}")
    exps = monomial_exponents(nvars, degree)
    degrees = exps.sum(axis=1)
    assert len(exps) == comb(degree + nvars, nvars)
    shell = Basis(nvars, degree, exps, degrees, *(np.zeros(0, np.int64),) * 5)
    mi, mj, mk = _product_table(exps, degrees, degree, shell.indices_of)
    parent = np.full(len(exps), -1, dtype=np.int64)
    parent_var = np.full(len(exps), -1, dtype=np.int64)
    for m in range(1, len(exps)):
        v = int(np.nonzero(exps[m])[0][-1])  # lower the last variable present
        lowered = exps[m].copy()
        lowered[v] -= 1
        parent[m] = shell.index_of(lowered)
        parent_var[m] = v
    for arr in (exps, degrees, mi, mj, mk, parent, parent_var):
        arr.setflags(write=False)
    return Basis(nvars, degree, exps, degrees, mi, mj, mk, parent, parent_var)
