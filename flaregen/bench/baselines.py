"""The alternatives a kernel is timed against, on the same rays as the kernel.

Takes a system, its lens (or None) and rays; gives timed runs (:func:`baseline_candidates`,
for the benchmark's interleaved rounds) of NumPy (``PolySystem.evaluate``, the
monomial-chain + GEMM fast path, in the bench's dtype), numba (``@njit(fastmath=True)``
nested Horner on one thread, and numba compiling generated forms' lowerings; only when
numba is installed) and the exact tracer (``flaregen.trace``, float64; lens systems only),
and their figures from the rounds (:func:`baselines_from`).

numba runs the textbook multivariate Horner scheme (:func:`classic_horner`: one variable per
level, the one in most of the remaining terms), what a user would write; under ``fastmath``
its LLVM reassociates the products of one variable into powers (a degree-5 ghost: 156 FMAs
and 38 multiplications per ray).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..codegen import ir, lower
from ..codegen.builder import Builder, Lowered, finish, prologue
from ..lens.model import Lens
from ..poly.system import PolySystem
from ..rounds import Spread, wall_run
from ..trace import trace

__all__ = ["Baselines", "baseline_candidates", "baselines_from", "classic_horner",
           "numba_kernel"]

NUMPY_RAYS = 16384
TRACE_RAYS = 8192


@dataclass(frozen=True)
class Baselines:
    """One system's alternatives, ns per ray (None: not measured); ``numba`` with its spread,
    ``numba_forms`` numba compiling a generated form's lowering instead of textbook Horner."""

    numpy: float
    numba: Spread | None
    trace: float | None
    numba_forms: dict = field(default_factory=dict)


def _horner(b: Builder, terms: list[tuple[tuple[int, ...], float]], u: list[ir.Var]):
    """The Horner nest of ``terms``: factor the variable in most terms (ties: the lowest
    index), recurse on the quotient and on the rest; returns its expression."""
    counts = [sum(1 for m, _ in terms if m[v]) for v in range(len(u))]
    best = max(range(len(u)), key=lambda v: (counts[v], -v)) if u else 0
    if not u or counts[best] == 0:
        total = None
        for _, c in terms:
            coef = b.coef(c)
            total = coef if total is None else b.let(ir.Add(total, coef))
        return total
    rest = [(m, c) for m, c in terms if not m[best]]
    inner = [((*m[:best], m[best] - 1, *m[best + 1:]), c) for m, c in terms if m[best]]
    factor = _horner(b, inner, u)
    if not rest:
        return b.let(ir.Mul(u[best], factor))
    return b.let(ir.Fma(u[best], factor, _horner(b, rest, u)))


def classic_horner(system: PolySystem) -> Lowered:
    """The textbook nested multivariate Horner scheme of every output (see the module
    docstring)."""
    b = Builder()
    u = prologue(b, system)
    for k, (exps, coefs) in enumerate(zip(system.exponents, system.coefficients, strict=True)):
        terms = [(tuple(int(e) for e in row), c) for row, c in zip(exps, coefs, strict=True)]
        value = _horner(b, terms, u) if terms else ir.Num(0.0)
        b.statements.append(ir.Out(k, value))
    return finish("horner", b)


def _py_expr(node, dtype: str) -> str:
    """Python text of an IR expression of the straight-line forms (for numba)."""
    if isinstance(node, ir.Var):
        return node.name
    if isinstance(node, ir.Coef):
        return f"c{node.index}"
    if isinstance(node, ir.Num):
        return f"np.{dtype}({float(node.value)!r})"
    if isinstance(node, ir.Index) and node.array == "in" and isinstance(node.index, ir.Int):
        return f"x{node.index.value}[r]"
    if isinstance(node, ir.Mul):
        return f"({_py_expr(node.a, dtype)} * {_py_expr(node.b, dtype)})"
    if isinstance(node, ir.Add):
        return f"({_py_expr(node.a, dtype)} + {_py_expr(node.b, dtype)})"
    if isinstance(node, ir.Fma):
        return (f"({_py_expr(node.a, dtype)} * {_py_expr(node.b, dtype)} + "
                f"{_py_expr(node.c, dtype)})")
    raise TypeError(f"no Python form of IR node {node!r}")


def _py_loop_source(lowered, n_inputs: int, n_outputs: int, dtype: str) -> str:
    """``def kernel(X, Y, C)``: the lowered statements in a loop over the rays r of
    (inputs, N) ``X`` into (outputs, N) ``Y``. Rows and coefficients are bound to locals
    before the loop, so that LLVM sees unit-stride arrays and invariant coefficients (4x
    faster than indexing the 2-D arrays and ``C`` in the loop, measured)."""
    lines = ["def kernel(X, Y, C):"]
    lines += [f"    x{v} = X[{v}]" for v in range(n_inputs)]
    lines += [f"    y{k} = Y[{k}]" for k in range(n_outputs)]
    lines += [f"    c{i} = C[{i}]" for i in range(len(lowered.coefficients))]
    lines.append("    for r in range(X.shape[1]):")
    for s in lowered.statements:
        if isinstance(s, ir.Let):
            lines.append(f"        {s.name} = {_py_expr(s.expr, dtype)}")
        elif isinstance(s, ir.Out):
            lines.append(f"        y{s.index}[r] = {_py_expr(s.expr, dtype)}")
        else:
            raise TypeError(f"no Python form of IR statement {s!r}")
    return "\n".join(lines) + "\n"


def numba_kernel(system: PolySystem, dtype: str, lowered: Lowered | None = None):
    """``kernel(X, Y, C)`` over (n_inputs, N) -> (n_outputs, N) arrays, nested Horner (or
    another straight-line ``lowered`` form of ``system``) compiled by numba with
    ``fastmath``, and its coefficients ``C``; None when numba is not installed."""
    try:
        import numba
    except ImportError:
        return None
    lowered = classic_horner(system) if lowered is None else lowered
    source = _py_loop_source(lowered, system.n_inputs, system.n_outputs, dtype)
    namespace = {"np": np}
    exec(compile(source, f"<numba {lowered.form} of {system!r}>", "exec"), namespace)
    kernel = numba.njit(fastmath=True)(namespace["kernel"])
    return kernel, lowered.coefficients.astype(dtype)


def _numba_runs(made, soa: np.ndarray, n_outputs: int) -> dict:
    """One numba kernel timed through two call paths. Its coefficients, broadcast once, sit
    in its stack frame as 32-byte vectors at an address only 16-byte aligned by the caller's
    stack: in one process a path gets every FMA operand aligned or every other one split
    across cache lines (a degree-5 ghost 4.0-4.3 against 5.4-5.9 ns per ray, measured), and
    the two paths differ by 16 bytes; the faster counts (:func:`baselines_from`)."""
    kernel, coefs = made
    out = np.empty((n_outputs, soa.shape[1]), dtype=soa.dtype)
    kernel(soa, out, coefs)  # compiled here, outside the timed runs
    return {"direct": wall_run(lambda: kernel(soa, out, coefs), soa.shape[1]),
            "partial": wall_run(functools.partial(kernel, soa, out, coefs), soa.shape[1])}


def _trace_run(system: PolySystem, lens: Lens | None, x: np.ndarray):
    """The exact tracer on the same rays (lens systems of inputs x, y, dx, dy [, lambda])."""
    if lens is None or system.info.lens is None or system.inputs[:4] != ("x", "y", "dx", "dy"):
        return None
    wl = system.info.wavelength_nm
    if wl is None:
        wl = x[:, system.inputs.index("lambda")]
    rays = np.ascontiguousarray(x[:, :4])
    return wall_run(lambda: trace(lens, rays, wl, ghost=system.info.ghost), len(rays))


def baseline_candidates(system: PolySystem, lens, x: np.ndarray, soa: np.ndarray, dtype: str,
                        forms=()) -> dict:
    """The baselines of ``system`` on rays ``x`` (row-major) and ``soa`` (its
    structure-of-arrays copy in ``dtype``) as candidates of interleaved rounds: keys
    ``("numpy",)``, ``("numba", path)``, ``("numba", path, form)`` (numba compiling the
    lowering of each of ``forms``) and ``("trace",)``."""
    xn = x[:NUMPY_RAYS]
    runs = {("numpy",): wall_run(lambda: system.evaluate(xn, dtype), len(xn))}
    made = numba_kernel(system, dtype)
    if made is not None:
        runs.update({("numba", path): fn for path, fn in
                     _numba_runs(made, soa, system.n_outputs).items()})
        for form in forms:
            made = numba_kernel(system, dtype, lower(system, form, dtype))
            runs.update({("numba", path, form): fn for path, fn in
                         _numba_runs(made, soa, system.n_outputs).items()})
    trace_run = _trace_run(system, lens, x[:TRACE_RAYS])
    if trace_run is not None:
        runs["trace",] = trace_run
    return runs


def _best_path(spreads: dict, *rest) -> Spread | None:
    found = [spreads[key] for key in spreads if key[0] == "numba" and key[2:] == rest]
    return min(found, key=lambda s: s.median) if found else None


def baselines_from(spreads: dict, forms=()) -> Baselines:
    """The baselines' figures from the interleaved rounds of :func:`baseline_candidates`
    (numba: the faster call path)."""
    numba = _best_path(spreads)
    trace_spread = spreads.get(("trace",))
    return Baselines(numpy=spreads["numpy",].median, numba=numba,
                     trace=None if trace_spread is None else trace_spread.median,
                     numba_forms={form: _best_path(spreads, form) for form in forms
                                  if _best_path(spreads, form) is not None})
