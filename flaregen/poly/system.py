"""PolySystem: an immutable system of sparse multivariate polynomials, one per output.

Every stage after the transfer works on this one type: passes take a PolySystem and return a
new one, the code generator lowers one, the benchmark times one. A system need not come from a
lens: :meth:`PolySystem.from_terms` wraps any polynomials.

The polynomials are in the normalised variables u_i = (X_i - input_offset[i]) /
input_scale[i] of the raw inputs X (offset 0 and scale 1 unless a pass or the wavelength input
chose otherwise); :meth:`PolySystem.evaluate` takes raw inputs. Terms of each output are kept in
graded order, duplicates summed, exact zeros dropped.

:meth:`PolySystem.evaluate` is the NumPy fast path: per chunk of :data:`EVAL_CHUNK` rays, every
monomial any output uses is computed once as a lower monomial times one input (the parent
chain), then one matrix product with the (outputs, monomials) coefficient matrix gives every
output. :meth:`PolySystem.evaluate_direct` is the plain per-output sum of power products it is
tested against.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError

__all__ = ["EVAL_CHUNK", "MonomialChain", "PolySystem", "SystemInfo", "monomial_chain",
           "monomial_values", "power_table"]

EVAL_CHUNK = 4096  # rays per chunk of the fast evaluator: its monomial table stays in cache


def power_table(u: np.ndarray, degree: int) -> list[np.ndarray]:
    """Per input v, the (N, degree + 1) table of u[:, v] ** e (by repeated products)."""
    tables = []
    for v in range(u.shape[1]):
        table = np.empty((u.shape[0], degree + 1))
        table[:, 0] = 1.0
        for e in range(1, degree + 1):
            np.multiply(table[:, e - 1], u[:, v], out=table[:, e])
        tables.append(table)
    return tables


def monomial_values(powers: list[np.ndarray], exps: np.ndarray) -> np.ndarray:
    """Values (N, T) of the monomials ``exps`` (T, n) from a :func:`power_table`."""
    values = np.ones((powers[0].shape[0], len(exps))) if powers else np.ones((1, len(exps)))
    for v, table in enumerate(powers):
        if exps[:, v].any():
            values *= table[:, exps[:, v]]
    return values


@dataclass(frozen=True)
class MonomialChain:
    """Monomials closed under taking parents, each a lower monomial times one input.

    ``exponents`` (T, n) starts with the constant monomial; ``steps`` lists per (degree,
    input) ``(start, stop, parents, v)``: rows ``start:stop`` are rows ``parents`` times input
    ``v`` (parents come earlier). ``matrix`` (outputs, T) holds the coefficients.
    """

    exponents: np.ndarray
    steps: tuple[tuple[int, int, np.ndarray, int], ...]
    matrix: np.ndarray


def _parent_input(m: tuple[int, ...], present: set) -> int:
    """The input to lower ``m`` by: one whose parent is already present, else the last one."""
    used = [v for v, e in enumerate(m) if e]
    for v in used:
        if _lower(m, v) in present:
            return v
    return used[-1]


def _lower(m: tuple[int, ...], v: int) -> tuple[int, ...]:
    return (*m[:v], m[v] - 1, *m[v + 1:])


def monomial_chain(exponents: Sequence[np.ndarray], coefficients: Sequence[np.ndarray],
                   n_inputs: int) -> MonomialChain:
    """The :class:`MonomialChain` of the union of ``exponents`` (one table per output)."""
    present = {tuple(int(e) for e in row) for table in exponents for row in table}
    present.add((0,) * n_inputs)
    parent_of: dict[tuple[int, ...], tuple[tuple[int, ...], int]] = {}
    todo = sorted(present, key=sum)
    while todo:
        m = todo.pop()
        if sum(m) == 0 or m in parent_of:
            continue
        v = _parent_input(m, present)
        parent = _lower(m, v)
        parent_of[m] = (parent, v)
        if parent not in present:
            present.add(parent)
            todo.append(parent)
    order = sorted(present, key=lambda m: (sum(m), parent_of.get(m, ((), -1))[1], m))
    index = {m: i for i, m in enumerate(order)}
    steps = []
    start = 1
    while start < len(order):
        key = (sum(order[start]), parent_of[order[start]][1])
        stop = start
        while stop < len(order) and (sum(order[stop]), parent_of[order[stop]][1]) == key:
            stop += 1
        parents = np.array([index[parent_of[m][0]] for m in order[start:stop]], dtype=np.intp)
        steps.append((start, stop, parents, key[1]))
        start = stop
    matrix = np.zeros((len(exponents), len(order)))
    for k, (table, coefs) in enumerate(zip(exponents, coefficients, strict=True)):
        for row, c in zip(table, coefs, strict=True):
            matrix[k, index[tuple(int(e) for e in row)]] += c
    exps = np.array(order, dtype=np.int64).reshape(len(order), n_inputs)
    return MonomialChain(exps, tuple(steps), matrix)


def _chain_evaluate(chain: MonomialChain, ut: np.ndarray, dtype) -> np.ndarray:
    """Outputs (n_outputs, N) at normalised inputs ``ut`` (n_inputs, N), chunk by chunk."""
    n = ut.shape[1]
    out = np.empty((chain.matrix.shape[0], n), dtype=dtype)
    matrix = chain.matrix.astype(dtype, copy=False)
    table = np.empty((len(chain.exponents), min(n, EVAL_CHUNK)), dtype=dtype)
    for lo in range(0, n, EVAL_CHUNK):
        hi = min(n, lo + EVAL_CHUNK)
        m = table[:, :hi - lo]
        m[0] = 1.0
        for start, stop, parents, v in chain.steps:
            np.multiply(m[parents], ut[v, lo:hi], out=m[start:stop])
        np.matmul(matrix, m, out=out[:, lo:hi])
    return out


@dataclass(frozen=True)
class SystemInfo:
    """Where a system came from: its lens and path, wavelength, and the passes applied."""

    lens: object | None = None
    ghost: tuple[int, ...] | None = None
    wavelength_nm: float | None = None
    taylor_degree: int | None = None
    passes: tuple[str, ...] = ()
    notes: tuple[tuple[str, object], ...] = ()

    def with_pass(self, description: str, **notes) -> SystemInfo:
        return replace(self, passes=(*self.passes, description),
                       notes=(*self.notes, *sorted(notes.items())))

    def note(self, key: str, default=None):
        """The latest value recorded under ``key`` by a pass."""
        for k, v in reversed(self.notes):
            if k == key:
                return v
        return default


def _canonical(exps: np.ndarray, coefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort terms in graded order, sum duplicates, drop exact zeros; read-only arrays."""
    if len(coefs):
        degrees = exps.sum(axis=1)
        keys = np.lexsort((*(-exps[:, v] for v in range(exps.shape[1] - 1, -1, -1)), degrees))
        exps, coefs = exps[keys], coefs[keys]
        change = np.any(np.diff(exps, axis=0) != 0, axis=1)
        if not change.all():
            group = np.concatenate([[0], np.cumsum(change)])
            coefs = np.bincount(group, weights=coefs)
            exps = exps[np.concatenate([[0], np.nonzero(change)[0] + 1])]
        keep = coefs != 0.0
        exps, coefs = exps[keep], coefs[keep]
    exps = np.ascontiguousarray(exps, dtype=np.int64)
    coefs = np.ascontiguousarray(coefs, dtype=np.float64)
    exps.setflags(write=False)
    coefs.setflags(write=False)
    return exps, coefs


@dataclass(frozen=True, eq=False)
class PolySystem:
    """Polynomials ``outputs[k](u)`` with terms ``coefficients[k][t] * prod(u ** exponents[k][t])``.

    Attributes:
        inputs, outputs: names.
        exponents: per output an (T_k, n_inputs) int array.
        coefficients: per output a (T_k,) float64 array.
        input_offset, input_scale: u = (X - offset) / scale for raw inputs X.
        info: provenance (:class:`SystemInfo`).
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    exponents: tuple[np.ndarray, ...]
    coefficients: tuple[np.ndarray, ...]
    input_offset: tuple[float, ...] = ()
    input_scale: tuple[float, ...] = ()
    info: SystemInfo = field(default_factory=SystemInfo)
    roles: tuple = ()  # per output an OutputSpec (flaregen.outputs) or None; () derives them

    def __post_init__(self):
        n_in = len(self.inputs)
        if len(set(self.inputs)) != n_in or len(set(self.outputs)) != len(self.outputs):
            raise InputError(f"input and output names must be unique: {self.inputs} -> "
                             f"{self.outputs}")
        if len(self.exponents) != len(self.outputs) or len(self.coefficients) != len(
                self.outputs):
            raise InputError("need one exponent table and one coefficient list per output")
        exps, coefs = [], []
        for name, e, c in zip(self.outputs, self.exponents, self.coefficients, strict=True):
            e = np.asarray(e, dtype=np.int64).reshape(-1, n_in)
            c = np.asarray(c, dtype=np.float64).reshape(-1)
            if len(e) != len(c):
                raise InputError(f"output {name!r}: {len(e)} exponent rows, {len(c)} coefficients")
            if np.any(e < 0):
                raise InputError(f"output {name!r}: negative exponent")
            if not np.all(np.isfinite(c)):
                raise InputError(f"output {name!r}: non-finite coefficient")
            e, c = _canonical(e, c)
            exps.append(e)
            coefs.append(c)
        object.__setattr__(self, "exponents", tuple(exps))
        object.__setattr__(self, "coefficients", tuple(coefs))
        offset = tuple(float(v) for v in (self.input_offset or (0.0,) * n_in))
        scale = tuple(float(v) for v in (self.input_scale or (1.0,) * n_in))
        if len(offset) != n_in or len(scale) != n_in or not all(s != 0.0 for s in scale):
            raise InputError("input_offset and input_scale need one value per input, scale != 0")
        object.__setattr__(self, "input_offset", offset)
        object.__setattr__(self, "input_scale", scale)
        from ..outputs import default_roles

        roles = tuple(self.roles) if self.roles else default_roles(self.outputs)
        if len(roles) != len(self.outputs):
            raise InputError(f"need one role per output: {len(roles)} roles for outputs "
                             f"{self.outputs}")
        object.__setattr__(self, "roles", roles)

    # construction ------------------------------------------------------------------------
    @classmethod
    def from_terms(cls, inputs: Sequence[str],
                   terms: Mapping[str, Sequence[tuple[float, Sequence[int]]]],
                   input_offset: Sequence[float] | None = None,
                   input_scale: Sequence[float] | None = None,
                   info: SystemInfo | None = None, roles: Sequence = ()) -> PolySystem:
        """Wrap polynomials given as ``{output: [(coefficient, exponents), ...]}`` (``roles``:
        an :class:`~flaregen.outputs.OutputSpec` or None per output; by default only outputs
        named x, y, dx, dy have one)."""
        inputs = tuple(inputs)
        exps, coefs = [], []
        for name, rows in terms.items():
            rows = list(rows)
            for _, e in rows:
                if len(e) != len(inputs):
                    raise InputError(f"output {name!r}: exponent {tuple(e)} has {len(e)} "
                                     f"entries for {len(inputs)} inputs {inputs}")
            exps.append(np.array([e for _, e in rows], dtype=np.int64).reshape(-1, len(inputs)))
            coefs.append(np.array([c for c, _ in rows], dtype=np.float64))
        return cls(inputs, tuple(terms), tuple(exps), tuple(coefs),
                   () if input_offset is None else tuple(input_offset),
                   () if input_scale is None else tuple(input_scale), info or SystemInfo(),
                   tuple(roles))

    def with_terms(self, exponents: Sequence[np.ndarray], coefficients: Sequence[np.ndarray],
                   description: str, **changes) -> PolySystem:
        """A copy with new terms and ``description`` appended to the pass history."""
        info = changes.pop("info", self.info).with_pass(description, **changes.pop("notes", {}))
        return replace(self, exponents=tuple(exponents), coefficients=tuple(coefficients),
                       info=info, **changes)

    # properties --------------------------------------------------------------------------
    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def terms(self) -> int:
        """Total number of terms over all outputs."""
        return sum(len(c) for c in self.coefficients)

    @property
    def terms_per_output(self) -> tuple[int, ...]:
        return tuple(len(c) for c in self.coefficients)

    @property
    def degree(self) -> int:
        """Highest total degree of any term."""
        return max((int(e.sum(axis=1).max()) for e in self.exponents if len(e)), default=0)

    @property
    def is_normalised(self) -> bool:
        return any(o != 0.0 for o in self.input_offset) or any(s != 1.0 for s in self.input_scale)

    def output_index(self, name: str) -> int:
        try:
            return self.outputs.index(name)
        except ValueError:
            raise InputError(f"no output {name!r}; outputs: {', '.join(self.outputs)}") from None

    def output_terms(self, name: str) -> list[tuple[float, tuple[int, ...]]]:
        k = self.output_index(name)
        return [(float(c), tuple(int(v) for v in e))
                for c, e in zip(self.coefficients[k], self.exponents[k], strict=True)]

    def monomials(self) -> np.ndarray:
        """The distinct exponent rows used by any output, in graded order."""
        rows = [e for e in self.exponents if len(e)]
        if not rows:
            return np.zeros((0, self.n_inputs), dtype=np.int64)
        allrows = np.unique(np.concatenate(rows), axis=0)
        return _canonical(allrows, np.ones(len(allrows)))[0]

    # evaluation --------------------------------------------------------------------------
    def normalise_inputs(self, x: np.ndarray) -> np.ndarray:
        return (x - np.asarray(self.input_offset)) / np.asarray(self.input_scale)

    @functools.cached_property
    def chain(self) -> MonomialChain:
        """The monomials of the fast evaluator (computed once per system)."""
        return monomial_chain(self.exponents, self.coefficients, self.n_inputs)

    def _rows(self, x, what: str) -> tuple[np.ndarray, bool]:
        arr = np.asarray(x, dtype=np.float64)
        single = arr.ndim == 1
        arr = arr.reshape(-1, self.n_inputs) if single else arr
        if arr.ndim != 2 or arr.shape[1] != self.n_inputs:
            raise InputError(f"{what} needs shape (N, {self.n_inputs}) for inputs "
                             f"{self.inputs}, got {np.shape(x)}")
        return arr, single

    def evaluate(self, x, dtype=np.float64) -> np.ndarray:
        """Evaluate at raw inputs ``x`` (N, n_inputs) (or one point); returns (N, n_outputs).

        The fast path (see the module docstring), computed in ``dtype`` (float64 by default;
        float32 for a like-for-like baseline of float32 kernels)."""
        arr, single = self._rows(x, "evaluate")
        dtype = np.dtype(dtype)
        if dtype not in (np.float32, np.float64):
            raise InputError(f"evaluate computes in float32 or float64, not {dtype}")
        ut = np.ascontiguousarray(self.normalise_inputs(arr).T, dtype=dtype)
        out = _chain_evaluate(self.chain, ut, dtype).T
        return out[0] if single else out

    def evaluate_direct(self, x) -> np.ndarray:
        """Per-output sums of coefficient times power products, in float64: the plain
        reference the fast :meth:`evaluate` is tested against."""
        arr, single = self._rows(x, "evaluate_direct")
        powers = power_table(self.normalise_inputs(arr), self.degree)
        out = np.empty((arr.shape[0], self.n_outputs))
        for k, (e, c) in enumerate(zip(self.exponents, self.coefficients, strict=True)):
            out[:, k] = monomial_values(powers, e) @ c
        return out[0] if single else out

    # inspection --------------------------------------------------------------------------
    def to_sympy(self, normalised: bool = False):
        """Output polynomials as a list of sympy expressions in the input symbols (raw inputs
        unless ``normalised``)."""
        import sympy

        syms = sympy.symbols(list(self.inputs), real=True)
        if normalised or not self.is_normalised:
            vars_ = syms
        else:
            vars_ = [(s - o) / sc for s, o, sc in zip(syms, self.input_offset, self.input_scale,
                                                      strict=True)]
        exprs = []
        for e, c in zip(self.exponents, self.coefficients, strict=True):
            terms = [sympy.Float(float(ci), 17) * sympy.Mul(*[v**int(p) for v, p in
                                                             zip(vars_, row, strict=True)])
                     for ci, row in zip(c, e, strict=True)]
            exprs.append(sympy.Add(*terms))
        return exprs

    def __repr__(self) -> str:
        where = ""
        if self.info.ghost is not None or self.info.lens is not None:
            name = getattr(self.info.lens, "name", "?")
            where = f", {name} {self.info.ghost or 'primary'}"
        return (f"PolySystem({', '.join(self.inputs)} -> {', '.join(self.outputs)}; "
                f"{self.terms} terms, degree {self.degree}{where})")
