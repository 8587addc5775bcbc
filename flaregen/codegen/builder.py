"""What every lowering shares: the statement builder, the input prologue and the result.

:class:`Builder` collects IR statements (:mod:`flaregen.codegen.ir`) and the packed
coefficients they index, naming SSA temporaries; :func:`prologue` emits the inputs
u_i = (in[i] - offset_i) * (1 / scale_i); :func:`finish` wraps both into a :class:`Lowered`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..poly.system import PolySystem
from . import ir

__all__ = ["Builder", "Lowered", "finish", "prologue"]


@dataclass(frozen=True)
class Lowered:
    """A lowered kernel body: the per-ray statements (reading ``in[i]``, writing ``out[k]``),
    the packed coefficients they index as ``C[k]`` and integer tables (``table`` form)."""

    form: str
    statements: tuple
    coefficients: np.ndarray
    int_tables: dict[str, tuple[int, ...]] = field(default_factory=dict)

    @property
    def cost(self) -> ir.Cost:
        return ir.cost(self.statements)


class Builder:
    """Collects statements and packed coefficients; names SSA temporaries."""

    def __init__(self):
        self.statements: list = []
        self.coefs: list[float] = []
        self._temps = 0

    def coef(self, value: float) -> ir.Coef:
        self.coefs.append(float(value))
        return ir.Coef(len(self.coefs) - 1)

    def let(self, expr, prefix: str = "t") -> ir.Var:
        name = f"{prefix}{self._temps}"
        self._temps += 1
        self.statements.append(ir.Let(name, expr))
        return ir.Var(name)


def prologue(b: Builder, system: PolySystem) -> list[ir.Var]:
    """Emit u_i, the (normalised) inputs; returns their variables."""
    inputs = []
    for v, (off, scale) in enumerate(zip(system.input_offset, system.input_scale, strict=True)):
        raw = ir.Index("in", ir.Int(v))
        if off != 0.0:
            raw = ir.Add(raw, ir.Num(-off))
        if scale != 1.0:
            raw = ir.Mul(raw, ir.Num(1.0 / scale))
        name = f"u{v}"
        b.statements.append(ir.Let(name, raw))
        inputs.append(ir.Var(name))
    return inputs


def finish(form: str, b: Builder, tables=None) -> Lowered:
    coefs = np.array(b.coefs, dtype=np.float64)
    return Lowered(form, tuple(b.statements), coefs, dict(tables or {}))
