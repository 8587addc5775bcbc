"""Truncated power series (TPS): multivariate polynomials truncated at a total degree.

A :class:`TPS` is a dense coefficient vector over a :class:`~flaregen.poly.basis.Basis`;
arithmetic truncates every result at the basis degree, which is exactly the algebra of
Taylor expansions about the origin ("differential algebra"): running a computation on TPS
inputs ``x_i = x_i0 + dx_i`` yields the Taylor polynomial of the computation's result.

Operations: + - * (TPS or number), / (via the reciprocal), ** (non-negative integer), sqrt,
reciprocal, any function given by its Taylor coefficients at the constant part
(:meth:`TPS.apply_series`), partial derivatives, composition (:func:`compose`, substituting
TPS for the variables), and vectorised evaluation at many points. A product costs one
``bincount`` over the basis's precomputed product table (C(degree + 2 nvars, 2 nvars) entries:
6,435 for 4 variables at degree 7).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .basis import Basis, basis

__all__ = ["TPS", "compose", "evaluate_monomials", "variables"]


class TPS:
    """A truncated power series; immutable by convention (operations return new objects).

    ``coeffs`` has shape (M,) or (B, M): a batch of B series over one basis (e.g. one per
    wavelength), which every operation treats elementwise; numbers and arrays of shape (B,)
    combine with a batch as per-member constants.
    """

    __slots__ = ("basis", "coeffs")
    __array_priority__ = 1000  # numpy scalars on the left defer to TPS
    __array_ufunc__ = None     # numpy arrays on the left too

    def __init__(self, b: Basis, coeffs: np.ndarray):
        self.basis = b
        self.coeffs = coeffs

    # construction ------------------------------------------------------------------------
    @classmethod
    def constant(cls, b: Basis, value: float) -> TPS:
        c = np.zeros(b.size)
        c[0] = value
        return cls(b, c)

    @classmethod
    def variable(cls, b: Basis, index: int, value: float = 0.0) -> TPS:
        """The series of variable ``index`` expanded about ``value``: value + d_index."""
        c = np.zeros(b.size)
        c[0] = value
        unit = np.zeros(b.nvars, dtype=np.int64)
        unit[index] = 1
        c[b.index_of(unit)] = 1.0
        return cls(b, c)

    @property
    def const(self):
        """The constant part (the value at the expansion point): a float, or (B,) values."""
        c = self.coeffs[..., 0]
        return float(c) if c.ndim == 0 else c

    def _coerce(self, other) -> np.ndarray | None:
        if isinstance(other, TPS):
            if other.basis is not self.basis:
                raise ValueError("TPS operands live in different bases")
            return other.coeffs
        return None

    # arithmetic --------------------------------------------------------------------------
    def __add__(self, other):
        c = self._coerce(other)
        if c is not None:
            return TPS(self.basis, self.coeffs + c)
        other = np.asarray(other, dtype=float)
        out = np.array(np.broadcast_to(self.coeffs, (*np.broadcast_shapes(
            self.coeffs.shape[:-1], other.shape), self.basis.size)))
        out[..., 0] += other
        return TPS(self.basis, out)

    __radd__ = __add__

    def __neg__(self):
        return TPS(self.basis, -self.coeffs)

    def __sub__(self, other):
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, other):
        c = self._coerce(other)
        if c is None:
            return TPS(self.basis, self.coeffs * _per_member(other))
        b = self.basis
        terms = self.coeffs[..., b.mul_i] * c[..., b.mul_j]
        if terms.ndim == 1:
            return TPS(b, np.bincount(b.mul_k, weights=terms, minlength=b.size))
        batch = terms.shape[0]
        index = (b.mul_k[None, :] + b.size * np.arange(batch)[:, None]).ravel()
        prod = np.bincount(index, weights=terms.ravel(), minlength=batch * b.size)
        return TPS(b, prod.reshape(batch, b.size))

    __rmul__ = __mul__

    def __truediv__(self, other):
        if isinstance(other, TPS):
            return self * other.reciprocal()
        return TPS(self.basis, self.coeffs / _per_member(other))

    def __rtruediv__(self, other):
        return self.reciprocal() * other

    def __pow__(self, n: int):
        if not isinstance(n, int | np.integer) or n < 0:
            raise ValueError("TPS ** n needs a non-negative integer n")
        result = TPS.constant(self.basis, 1.0)
        base = self
        while n:
            if n & 1:
                result = result * base
            n >>= 1
            if n:
                base = base * base
        return result

    # functions ---------------------------------------------------------------------------
    def apply_series(self, derivatives_over_factorial: Sequence) -> TPS:
        """f(self) given f's Taylor coefficients a_k = f^(k)(c) / k! at c = self.const
        (numbers, or (B,) arrays for a batch)."""
        h = TPS(self.basis, self.coeffs.copy())
        h.coeffs[..., 0] = 0.0
        a = list(derivatives_over_factorial)[: self.basis.degree + 1]
        result = TPS(self.basis, np.zeros_like(self.coeffs)) + a[-1]
        for ak in reversed(a[:-1]):
            result = result * h + ak
        return result

    def sqrt(self) -> TPS:
        c = self.const
        if not np.all(np.asarray(c) > 0.0):
            raise ValueError(f"sqrt of a series with constant part {c} (must be > 0)")
        # sqrt(c + h) = sqrt(c) sum_k binom(1/2, k) (h / c)^k
        coeffs, term = [], np.sqrt(c)
        for k in range(self.basis.degree + 1):
            coeffs.append(term)
            term = term * (0.5 - k) / (k + 1) / c
        return self.apply_series(coeffs)

    def reciprocal(self) -> TPS:
        c = self.const
        if np.any(np.asarray(c) == 0.0):
            raise ZeroDivisionError("reciprocal of a series with zero constant part")
        return self.apply_series([(-1.0) ** k / c ** (k + 1)
                                  for k in range(self.basis.degree + 1)])

    def derivative(self, var: int) -> TPS:
        """Partial derivative with respect to variable ``var`` (degree drops by one)."""
        src, dst, factor = self.basis.derivative_maps[var]
        out = np.zeros(self.basis.size)
        out[dst] = self.coeffs[src] * factor
        return TPS(self.basis, out)

    def truncate(self, degree: int) -> TPS:
        """Zero every term above ``degree`` (same basis)."""
        out = self.coeffs.copy()
        out[self.basis.degrees > degree] = 0.0
        return TPS(self.basis, out)

    def __call__(self, points) -> np.ndarray:
        """Evaluate at ``points`` (N, nvars) or (nvars,)."""
        pts = np.asarray(points, dtype=float)
        single = pts.ndim == 1
        values = evaluate_monomials(self.basis, pts.reshape(-1, self.basis.nvars)) @ self.coeffs
        return values[0] if single else values

    def __repr__(self) -> str:
        nz = np.count_nonzero(self.coeffs)
        return f"TPS(nvars={self.basis.nvars}, degree={self.basis.degree}, nonzero={nz})"


def _per_member(value):
    """A number, or (B,) values as a column that scales each member's coefficients."""
    arr = np.asarray(value, dtype=float)
    return arr if arr.ndim == 0 else arr[..., None]


def variables(nvars: int, degree: int, at: Sequence[float] | None = None) -> list[TPS]:
    """The ``nvars`` identity series of a new basis, expanded about ``at`` (default 0)."""
    b = basis(nvars, degree)
    at = [0.0] * nvars if at is None else list(at)
    return [TPS.variable(b, i, at[i]) for i in range(nvars)]


def evaluate_monomials(b: Basis, points: np.ndarray) -> np.ndarray:
    """Values (N, M) of every monomial of ``b`` at ``points`` (N, nvars), via parent chains."""
    n = points.shape[0]
    out = np.empty((n, b.size))
    out[:, 0] = 1.0
    for m in range(1, b.size):
        out[:, m] = out[:, b.parent[m]] * points[:, b.parent_var[m]]
    return out


def compose(outer: Sequence[TPS], inner: Sequence[TPS]) -> list[TPS]:
    """Substitute ``inner`` (one TPS per variable of the outer basis, all in one basis) into
    each of ``outer``; the result is truncated at the inner basis's degree.

    Exact truncation of the true composition when the outer series are polynomials (always the
    case here) or when the inner series have zero constant parts.
    """
    if not outer:
        return []
    ob = outer[0].basis
    if len(inner) != ob.nvars:
        raise ValueError(f"compose needs {ob.nvars} inner series, got {len(inner)}")
    ib = inner[0].basis
    monos = np.empty((ob.size, ib.size))
    monos[0] = TPS.constant(ib, 1.0).coeffs
    for m in range(1, ob.size):
        monos[m] = (TPS(ib, monos[ob.parent[m]]) * inner[ob.parent_var[m]]).coeffs
    stacked = np.stack([o.coeffs for o in outer])
    return [TPS(ib, row) for row in stacked @ monos]
