"""A tiny statement/expression form for kernel bodies.

Lowerings (:mod:`flaregen.codegen.forms`) build it; the C++ printer
(:mod:`flaregen.codegen.printer`) prints it; :func:`cost` counts its arithmetic. The nodes are
immutable NamedTuples.

Expressions: ``Var`` (a named value), ``Coef`` (entry of the kernel's packed coefficient
array), ``Num`` (a floating literal), ``Int`` (an integer literal), ``Mul``, ``Add``,
``Fma`` (a * b + c), ``Call`` (a runtime helper), ``Pow`` (an integer power with a
compile-time exponent, unrolled by the C++ runtime's ``fg_pow``), ``Index`` (array element).
Statements: ``Let`` (a new constant), ``Acc`` (a new mutable accumulator), ``AddTo``
(accumulate), ``Out`` (store output k), ``Array`` (a local array), ``SetAt`` (store to an
array element), ``For`` (a counted loop; only the data-driven ``table`` form uses it).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Acc", "Add", "AddTo", "Array", "Call", "Coef", "Cost", "Fma", "For", "Index", "Int",
           "Let", "Mul", "Num", "Out", "Pow", "SetAt", "Var", "cost", "pow_multiplies"]


class Var(NamedTuple):
    name: str


class Coef(NamedTuple):
    index: int


class Num(NamedTuple):
    value: float


class Int(NamedTuple):
    value: int


class Mul(NamedTuple):
    a: object
    b: object


class Add(NamedTuple):
    a: object
    b: object


class Fma(NamedTuple):
    """a * b + c."""

    a: object
    b: object
    c: object


class Call(NamedTuple):
    fn: str
    args: tuple


class Pow(NamedTuple):
    """base ** exponent, exponent a compile-time integer >= 1."""

    base: object
    exponent: int


class Index(NamedTuple):
    array: str
    index: object


class Let(NamedTuple):
    name: str
    expr: object


class Acc(NamedTuple):
    name: str
    expr: object


class AddTo(NamedTuple):
    name: str
    expr: object


class Out(NamedTuple):
    index: int
    expr: object


class Array(NamedTuple):
    name: str
    size: int


class SetAt(NamedTuple):
    array: str
    index: object
    expr: object


class For(NamedTuple):
    var: str
    start: object
    stop: object
    trips: int
    body: tuple


class Cost(NamedTuple):
    """Floating-point operations per ray."""

    muls: int = 0
    adds: int = 0
    fmas: int = 0

    def __add__(self, other):
        return Cost(self.muls + other.muls, self.adds + other.adds, self.fmas + other.fmas)

    def scaled(self, k: int) -> Cost:
        return Cost(self.muls * k, self.adds * k, self.fmas * k)

    @property
    def flops(self) -> int:
        return self.muls + self.adds + 2 * self.fmas


def _ipow_cost(exponent: int) -> int:
    """Multiplications of repeated squaring as the runtime's fg_ipow does it."""
    return exponent.bit_length() + bin(exponent).count("1")


def _pow_chain(exponent: int) -> list[int]:
    """The powers ``fg_pow<exponent>`` multiplies out: squaring halves an even exponent, one
    multiplication lowers an odd one."""
    chain = []
    while exponent > 1:
        chain.append(exponent)
        exponent = exponent // 2 if exponent % 2 == 0 else exponent - 1
    return chain


def pow_multiplies(exponent: int) -> int:
    """Multiplications of one ``fg_pow<exponent>``."""
    return len(_pow_chain(exponent))


def _collect_pows(e, seen: set) -> None:
    """Add the (base, power) products of every Pow in ``e`` to ``seen``."""
    if isinstance(e, Pow):
        seen.update((e.base, p) for p in _pow_chain(e.exponent))
        _collect_pows(e.base, seen)
    elif isinstance(e, Mul | Add | Fma):
        for part in e:
            _collect_pows(part, seen)
    elif isinstance(e, Call):
        for a in e.args:
            _collect_pows(a, seen)


def _expr_cost(e) -> Cost:
    if isinstance(e, Mul):
        return Cost(1, 0, 0) + _expr_cost(e.a) + _expr_cost(e.b)
    if isinstance(e, Add):
        return Cost(0, 1, 0) + _expr_cost(e.a) + _expr_cost(e.b)
    if isinstance(e, Fma):
        return Cost(0, 0, 1) + _expr_cost(e.a) + _expr_cost(e.b) + _expr_cost(e.c)
    if isinstance(e, Pow):  # counted once per distinct product by cost()
        return _expr_cost(e.base)
    if isinstance(e, Call):
        base = sum((_expr_cost(a) for a in e.args), Cost())
        if e.fn == "fg_ipow":
            return base + Cost(_ipow_cost(e.args[1].value), 0, 0)
        return base
    if isinstance(e, Index) and not isinstance(e.index, Int | Var):
        return Cost()  # integer index arithmetic is not floating point work
    return Cost()


def cost(statements) -> Cost:
    """Floating-point multiplications, additions and FMAs that one ray executes.

    ``Pow`` nodes are pure and always inlined, so the compiler computes each power of a base
    once: their multiplications count once per distinct (base, power) in the statements.
    """
    pows: set = set()
    for s in statements:
        if isinstance(s, Let | Acc | Out | SetAt | AddTo):
            _collect_pows(s.expr, pows)
    return _cost(statements) + Cost(len(pows), 0, 0)


def _cost(statements) -> Cost:
    total = Cost()
    for s in statements:
        if isinstance(s, For):
            total = total + _cost(s.body).scaled(s.trips)
        elif isinstance(s, AddTo) and isinstance(s.expr, Mul):  # contracted to an FMA
            total = total + Cost(0, 0, 1) + _expr_cost(s.expr.a) + _expr_cost(s.expr.b)
        elif isinstance(s, AddTo):
            total = total + Cost(0, 1, 0) + _expr_cost(s.expr)
        elif isinstance(s, Let | Acc | Out | SetAt):
            total = total + _expr_cost(s.expr)
    return total
