"""C++ printer of the kernel IR: one method per node type, deterministic literals.

Floating literals are the shortest digits that read back as the value rounded to the dtype
(float32 or float64) exactly, with an ``f`` suffix for float32, so the same system always
prints the same bytes and the compiler does no second rounding. ``a * b + c`` is
printed as such and contracted to an FMA by the compiler (``-ffp-contract=fast``); no ``pow``
is ever printed (``Pow`` prints the runtime's compile-time ``fg_pow<E>(x)``). Unknown nodes
raise ``TypeError`` (strict printing).
"""

from __future__ import annotations

import math
from functools import singledispatchmethod

import numpy as np

from . import ir

__all__ = ["CppPrinter", "format_literal"]

CTYPES = {"float32": "float", "float64": "double"}


def format_literal(value: float, dtype: str) -> str:
    """The shortest C++ literal that reads back as ``value`` rounded to ``dtype`` exactly
    (round-trip digits of the float32 or float64 value, ``f`` suffix for float32)."""
    if not math.isfinite(value):
        raise ValueError(f"cannot print non-finite coefficient {value!r}")
    if dtype == "float32":
        with np.errstate(over="ignore"):
            single = np.float32(value)
        if not np.isfinite(single):
            raise ValueError(f"coefficient {value!r} overflows float32")
        text = np.format_float_scientific(single, unique=True, trim="-") if (
            single != 0 and not 1e-4 <= abs(single) < 1e16) else np.format_float_positional(
            single, unique=True, trim="-")
    else:
        text = repr(float(value))
    if "e" not in text and "." not in text:
        text += ".0"
    return text + ("f" if dtype == "float32" else "")


class CppPrinter:
    """Prints IR expressions and statements for one dtype."""

    def __init__(self, dtype: str, value_type: str | None = None):
        """``value_type``: the C++ type of the values (default the dtype's scalar type), e.g.
        a template parameter that may be a vector; then every assigned expression is printed
        as ``fg_as<R>(...)`` so that scalar-valued ones (constants) become values too."""
        if dtype not in CTYPES:
            raise ValueError(f"unknown dtype {dtype!r}; accepted: {', '.join(CTYPES)}")
        self.dtype = dtype
        self.ctype = value_type or CTYPES[dtype]
        self._value = (lambda text: f"fg_as<{value_type}>({text})") if value_type else str

    # expressions -----------------------------------------------------------------------
    @singledispatchmethod
    def expr(self, node) -> str:
        raise TypeError(f"cannot print {type(node).__name__} node {node!r}")

    @expr.register
    def _(self, node: ir.Var) -> str:
        return node.name

    @expr.register
    def _(self, node: ir.Coef) -> str:
        return f"C[{node.index}]"

    @expr.register
    def _(self, node: ir.Num) -> str:
        return format_literal(node.value, self.dtype)

    @expr.register
    def _(self, node: ir.Int) -> str:
        return str(int(node.value))

    @expr.register
    def _(self, node: ir.Index) -> str:
        return f"{node.array}[{self.expr(node.index)}]"

    @expr.register
    def _(self, node: ir.Call) -> str:
        return f"{node.fn}({', '.join(self.expr(a) for a in node.args)})"

    @expr.register
    def _(self, node: ir.Pow) -> str:
        exponent = int(node.exponent)
        if exponent < 1:
            raise ValueError(f"Pow needs an exponent >= 1, got {exponent}")
        return f"fg_pow<{exponent}>({self.expr(node.base)})"

    @expr.register
    def _(self, node: ir.Mul) -> str:
        return f"{self._factor(node.a)} * {self._factor(node.b)}"

    @expr.register
    def _(self, node: ir.Add) -> str:
        return f"{self.expr(node.a)} + {self.expr(node.b)}"

    @expr.register
    def _(self, node: ir.Fma) -> str:
        return f"{self._factor(node.a)} * {self._factor(node.b)} + {self.expr(node.c)}"

    def _factor(self, node) -> str:
        text = self.expr(node)
        return f"({text})" if isinstance(node, ir.Add | ir.Fma) else text

    # statements ------------------------------------------------------------------------
    def statements(self, nodes, indent: int = 1) -> list[str]:
        lines: list[str] = []
        for node in nodes:
            lines.extend(self.statement(node, indent))
        return lines

    @singledispatchmethod
    def statement(self, node, indent: int = 1) -> list[str]:
        raise TypeError(f"cannot print {type(node).__name__} statement {node!r}")

    @statement.register
    def _(self, node: ir.Let, indent: int = 1) -> list[str]:
        return [f"{'    ' * indent}const {self.ctype} {node.name} = "
                f"{self._value(self.expr(node.expr))};"]

    @statement.register
    def _(self, node: ir.Acc, indent: int = 1) -> list[str]:
        return [f"{'    ' * indent}{self.ctype} {node.name} = {self._value(self.expr(node.expr))};"]

    @statement.register
    def _(self, node: ir.AddTo, indent: int = 1) -> list[str]:
        return [f"{'    ' * indent}{node.name} += {self.expr(node.expr)};"]

    @statement.register
    def _(self, node: ir.Out, indent: int = 1) -> list[str]:
        return [f"{'    ' * indent}out[{node.index}] = {self._value(self.expr(node.expr))};"]

    @statement.register
    def _(self, node: ir.Array, indent: int = 1) -> list[str]:
        return [f"{'    ' * indent}{self.ctype} {node.name}[{node.size}];"]

    @statement.register
    def _(self, node: ir.SetAt, indent: int = 1) -> list[str]:
        return [f"{'    ' * indent}{node.array}[{self.expr(node.index)}] = "
                f"{self._value(self.expr(node.expr))};"]

    @statement.register
    def _(self, node: ir.For, indent: int = 1) -> list[str]:
        pad = "    " * indent
        head = (f"{pad}for (int {node.var} = {self.expr(node.start)}; {node.var} < "
                f"{self.expr(node.stop)}; ++{node.var}) {{")
        return [head, *self.statements(node.body, indent + 1), f"{pad}}}"]
