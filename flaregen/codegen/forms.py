"""Lowerings of a PolySystem to kernel bodies in the IR of :mod:`flaregen.codegen.ir`.

Each form takes a :class:`~flaregen.poly.PolySystem` and returns a :class:`Lowered`: the
per-ray statements (reading ``in[i]``, writing ``out[k]``), the packed coefficient array the
statements index as ``C[k]``, integer tables (``table`` form only) and the cost per ray.

- ``naive``: every term as its coefficient times ``fg_ipow(u, e)`` per variable (a run-time
  repeated-squaring loop, the seed's faster pow), summed per output.
- ``monomial``: lentil-style: per output a sum of coefficient times ``fg_pow<e>(u)`` per
  variable, with compile-time exponents that the runtime unrolls and always inlines (the
  strongest plain-sum baseline: what a good compiler makes of emitted power products).
- ``table``: the seed's ``memo_all``: a table of every power of every input, then a loop over
  a coefficient/exponent table per output (data-driven, not straight-line).
- ``shared``: every monomial any output uses computed once, each as a lower monomial times one
  input, shared by all outputs; then per output a sum of coefficient * monomial as FMAs
  (split over up to four accumulators so the sum is not one long dependency chain).
- ``horner``: nested multivariate Horner per output, factoring by inputs and products of
  two inputs so that every level brings in a term (:mod:`flaregen.codegen.horner`).
- ``invariant``: the outputs of a rotationally symmetric lens as polynomials of the rotation
  invariants, Horner for the others (:mod:`flaregen.codegen.invariant`); plain Horner for a
  system without that symmetry.

Every form starts with the prologue u_i = (in[i] - offset_i) * (1 / scale_i) when the system
normalises its inputs. ``monomial``, ``shared``, ``horner`` and ``invariant`` are
straight-line: no loop, branch or run-time pow.
"""

from __future__ import annotations

from ..errors import OptionError
from ..poly.system import PolySystem
from . import ir
from .builder import Builder, Lowered, finish, prologue
from .horner import lower_horner
from .invariant import basis_coefficients, layout, lower_invariant

__all__ = ["FORMS", "Lowered", "lower"]


# naive ----------------------------------------------------------------------------------
def _lower_naive(system: PolySystem) -> Lowered:
    b = Builder()
    u = prologue(b, system)
    for k, (exps, coefs) in enumerate(zip(system.exponents, system.coefficients, strict=True)):
        acc = f"acc{k}"
        b.statements.append(ir.Acc(acc, ir.Num(0.0)))
        for row, c in zip(exps, coefs, strict=True):
            term = b.coef(c)
            factors = [ir.Call("fg_ipow", (u[v], ir.Int(int(e)))) for v, e in enumerate(row) if e]
            if not factors:
                b.statements.append(ir.AddTo(acc, term))
                continue
            prod = factors[0]
            for f in factors[1:]:
                prod = ir.Mul(prod, f)
            b.statements.append(ir.AddTo(acc, ir.Mul(term, prod)))
        b.statements.append(ir.Out(k, ir.Var(acc)))
    return finish("naive", b)


# monomial -------------------------------------------------------------------------------
def _lower_monomial(system: PolySystem) -> Lowered:
    b = Builder()
    u = prologue(b, system)
    for k, (exps, coefs) in enumerate(zip(system.exponents, system.coefficients, strict=True)):
        acc = f"acc{k}"
        b.statements.append(ir.Acc(acc, ir.Num(0.0)))
        for row, c in zip(exps, coefs, strict=True):
            term = b.coef(c)
            for v, e in enumerate(row):
                if e:
                    term = ir.Mul(term, u[v] if e == 1 else ir.Pow(u[v], int(e)))
            b.statements.append(ir.AddTo(acc, term))
        b.statements.append(ir.Out(k, ir.Var(acc)))
    return finish("monomial", b)


# table ----------------------------------------------------------------------------------
def _lower_table(system: PolySystem) -> Lowered:
    b = Builder()
    u = prologue(b, system)
    n_in = system.n_inputs
    top = max(system.degree, 1)
    stride = top + 1
    b.statements.append(ir.Array("P", n_in * stride))
    for v in range(n_in):
        b.statements.append(ir.SetAt("P", ir.Int(v * stride), ir.Num(1.0)))
        b.statements.append(ir.SetAt("P", ir.Int(v * stride + 1), u[v]))
        for e in range(2, stride):
            b.statements.append(ir.SetAt("P", ir.Int(v * stride + e),
                                         ir.Mul(ir.Index("P", ir.Int(v * stride + e - 1)), u[v])))
    exps_flat: list[int] = []
    starts = [0]
    for exps, coefs in zip(system.exponents, system.coefficients, strict=True):
        for row, c in zip(exps, coefs, strict=True):
            b.coef(c)
            exps_flat.extend(int(e) for e in row)
        starts.append(len(b.coefs))
    for k in range(system.n_outputs):
        acc = f"acc{k}"
        b.statements.append(ir.Acc(acc, ir.Num(0.0)))
        prod = ir.Index("C", ir.Var("t"))
        for v in range(n_in):
            power = ir.Index("P", ir.Add(ir.Int(v * stride),
                                         ir.Index("E", ir.Add(ir.Mul(ir.Var("t"), ir.Int(n_in)),
                                                              ir.Int(v)))))
            prod = ir.Mul(prod, power)
        loop = ir.For("t", ir.Index("S", ir.Int(k)), ir.Index("S", ir.Int(k + 1)),
                      starts[k + 1] - starts[k], (ir.AddTo(acc, prod),))
        b.statements.append(loop)
        b.statements.append(ir.Out(k, ir.Var(acc)))
    return finish("table", b, {"E": tuple(exps_flat), "S": tuple(starts)})


# shared ---------------------------------------------------------------------------------
def _monomial_names(b: Builder, system: PolySystem, u: list[ir.Var]) -> dict:
    """Emit every monomial the system uses (and the parents they need), degree by degree."""
    names: dict[tuple[int, ...], object] = {}
    n_in = system.n_inputs
    for v in range(n_in):
        unit = [0] * n_in
        unit[v] = 1
        names[tuple(unit)] = u[v]

    def ensure(m: tuple[int, ...]):
        if m in names:
            return names[m]
        options = [v for v in range(n_in) if m[v] and _lowered(m, v) in names]
        v = options[0] if options else max(i for i in range(n_in) if m[i])
        parent = ensure(_lowered(m, v))
        names[m] = b.let(ir.Mul(parent, u[v]), prefix="m")
        return names[m]

    for row in system.monomials():
        if row.sum() >= 1:
            ensure(tuple(int(e) for e in row))
    return names


def _lowered(m: tuple[int, ...], v: int) -> tuple[int, ...]:
    return (*m[:v], m[v] - 1, *m[v + 1:])


def _lower_shared(system: PolySystem) -> Lowered:
    b = Builder()
    u = prologue(b, system)
    names = _monomial_names(b, system, u)
    chains = []
    for exps, coefs in zip(system.exponents, system.coefficients, strict=True):
        terms = [(tuple(int(e) for e in row), c) for row, c in zip(exps, coefs, strict=True)]
        n_acc = 1 if len(terms) <= 8 else 2 if len(terms) <= 32 else 4
        chains.append([terms[j::n_acc] for j in range(n_acc)])
    accs: list[list] = [[None] * len(c) for c in chains]
    depth = max((len(part) for c in chains for part in c), default=0)
    for step in range(depth):  # interleave the outputs' sums step by step
        for k, parts in enumerate(chains):
            for j, part in enumerate(parts):
                if step >= len(part):
                    continue
                m, c = part[step]
                coef = b.coef(c)
                mono = names.get(m)
                prev = accs[k][j]
                if mono is None:  # the constant term
                    expr = coef if prev is None else ir.Add(prev, coef)
                else:
                    expr = ir.Mul(coef, mono) if prev is None else ir.Fma(coef, mono, prev)
                accs[k][j] = b.let(expr, prefix=f"s{k}_")
    for k, parts in enumerate(accs):
        present = [a for a in parts if a is not None]
        if not present:
            b.statements.append(ir.Out(k, ir.Num(0.0)))
            continue
        total = present[0]
        for a in present[1:]:
            total = b.let(ir.Add(total, a), prefix=f"s{k}_")
        b.statements.append(ir.Out(k, total))
    return finish("shared", b)


def _lower_invariant(system: PolySystem, dtype: str = "float32") -> Lowered:
    """The invariant form with ``system``'s own layout and basis coefficients (a unit's
    lowering takes its layout from the structure: :mod:`flaregen.codegen.units`)."""
    plan = layout(system, dtype)
    values = basis_coefficients(system, plan, system.exponents, system.coefficients)
    return lower_invariant(system, plan, values)


FORMS = {"naive": _lower_naive, "table": _lower_table, "monomial": _lower_monomial,
         "shared": _lower_shared, "horner": lower_horner, "invariant": _lower_invariant}


def lower(system: PolySystem, form: str, dtype: str = "float32") -> Lowered:
    """Lower ``system`` to the named form (see :data:`FORMS`); ``dtype`` decides which
    outputs the ``invariant`` form evaluates in the invariants (their rounding)."""
    try:
        fn = FORMS[form]
    except KeyError:
        raise OptionError(f"unknown form {form!r}; accepted: {', '.join(FORMS)}") from None
    return fn(system, dtype) if form == "invariant" else fn(system)
