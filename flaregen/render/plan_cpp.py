"""The core's field checks, generated from the plan schema (:mod:`.plan_schema`).

Takes :data:`~.plan_schema.CONFIG` and :data:`~.plan_schema.TABLES`; returns the text of
``cpp_runtime/fg_plan_fields.hpp`` (``templates/plan_fields.hpp.j2``): the schema's
constants and ``check_plan_fields(p, kernels)``, which refuses the first field out of range
with the message :meth:`~.plan.RenderPlan.check` gives. The core is compiled from
``cpp_runtime/`` at install, so the header is committed; ``python -m
flaregen.render.plan_cpp`` rewrites it (then ``pip install -e .`` again).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from ..codegen.emit import environment
from ..resources import runtime_dir
from . import plan_schema as schema

__all__ = ["HEADER", "REGENERATE", "header_text", "write_header"]

HEADER = "fg_plan_fields.hpp"
REGENERATE = "python -m flaregen.render.plan_cpp"
_CTYPES = {"i4": "long long", "i8": "long long", "u8": "unsigned long long", "f8": "double"}
_SAFE = re.compile(r"[-A-Za-z0-9_ .,()\[\]<>=+^]*")
_PATH = re.compile(r"[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)?")


def _literal(text: str) -> str:
    if not _SAFE.fullmatch(text):
        raise ValueError(f"plan schema text {text!r} is not a plain C++ string")
    return f'"{text}"'


def _bound(b, row: tuple[str, ...], suffix: str) -> str:
    if isinstance(b, schema.Ref):
        base = (f"static_cast<long long>(b.{b.name})" if b.name in row
                else f"q_{b.name}")
        return f"{base} - {-b.offset}LL" if b.offset < 0 else (
            f"{base} + {b.offset}LL" if b.offset else base)
    return f"{b}{suffix}"


def _reals_condition(a: schema.Reals) -> str:
    terms = ["std::isfinite(v)"]
    if a.low is not None:
        terms.append(f"v {'>' if a.open_low else '>='} {float(a.low)!r}")
    if a.high is not None:
        terms.append(f"v {'<' if a.open_high else '<='} {float(a.high)!r}")
    return " && ".join(terms)


def _ints_condition(a: schema.Ints, row: tuple[str, ...], unsigned: bool) -> str:
    suffix = "ULL" if unsigned else "LL"
    spans = []
    for lo, hi in a.spans:
        if lo == hi:
            spans.append(f"v == {_bound(lo, row, suffix)}")
            continue
        # an unsigned value is never below 0 (and saying so is a compiler warning)
        terms = [] if unsigned and lo == 0 else [f"v >= {_bound(lo, row, suffix)}"]
        if hi is not None:
            terms.append(f"v <= {_bound(hi, row, suffix)}")
        spans.append(" && ".join(terms) or "true")
    return spans[0] if len(spans) == 1 else " || ".join(f"({s})" for s in spans)


def _condition(c: schema.Column, row: tuple[str, ...]) -> str:
    """The C++ condition that value ``v`` of ``c`` is accepted (``b``: the row)."""
    if isinstance(c.accept, schema.Reals):
        return _reals_condition(c.accept)
    return _ints_condition(c.accept, row, c.dtype == "u8")


def _check(c: schema.Column, owner: str, row: tuple[str, ...]) -> dict:
    """What the template prints for one column: the value's type and expression, the
    condition, the count of elements (array columns) and the accepted range's text."""
    if not _PATH.fullmatch(c.path):
        raise ValueError(f"plan schema path {c.path!r} is not a C++ member path")
    value = f"{owner}{c.path}"
    if c.shape:
        value += "[k]"
    if _CTYPES[c.dtype] == "long long":
        value = f"static_cast<long long>({value})"
    count = None
    if c.count:
        counter, factor = c.count
        count = f"{factor}LL * static_cast<long long>(b.{counter})" if factor != 1 else \
            f"static_cast<long long>(b.{counter})"
    return {"name": c.path, "ctype": _CTYPES[c.dtype], "value": value,
            "condition": _condition(c, row), "count": count,
            "accepted": _literal(str(c.accept))}


def header_text() -> str:
    """The generated header, byte for byte."""
    refs = sorted({r for cols in (schema.CONFIG, *schema.TABLES.values()) for c in cols
                   for r in c.refs if r in schema.QUANTITIES})
    tables = []
    for name, columns in schema.TABLES.items():
        row = tuple(c.path for c in columns)
        tables.append({"name": name, "literal": _literal(name),
                       "checks": [_check(c, "b.", row) for c in columns if c.accept]})
    constants = {"kMaxStops": schema.MAX_STOPS, "kMaxRims": schema.MAX_RIMS,
                 "kMaxReflections": schema.MAX_REFLECTIONS}
    return environment().get_template("plan_fields.hpp.j2").render(
        regenerate=REGENERATE, constants=constants,
        quantities=[(r, schema.QUANTITIES[r]) for r in refs],
        config=[_check(c, "p.", ()) | {"literal": _literal(c.path)} for c in schema.CONFIG],
        tables=tables)


def write_header(folder: Path | None = None) -> Path:
    """Write the header into ``folder`` (default: the runtime's ``cpp_runtime/``)."""
    path = Path(folder or runtime_dir()) / HEADER
    path.write_text(header_text(), encoding="utf-8")
    return path


if __name__ == "__main__":
    sys.stdout.write(f"wrote {write_header()}\n")
