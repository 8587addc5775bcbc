"""Units: the lowered code of one exponent structure, and the coefficient blocks it runs on.

Takes a system (a PolySystem or a piecewise one), a form and a dtype; gives its unit's name
(:func:`structure_key`, a digest of everything the code depends on), the unit lowered and
printed once (:func:`lower_unit`: its terms carry their own numbers as coefficients, which
gives the slot of every term in the unit's coefficient array) and, per kernel, the block of
coefficients in slot order (:func:`pack_coefficients`). An ``invariant`` unit's slots are its
basis coefficients (:mod:`.invariant`, projected from each kernel's terms) and the terms of
the outputs it evaluates in Horner; its layout is part of the structure. Systems are immutable,
so a system's keys are remembered while it lives (the compile pipeline, the ``auto`` form's
candidates and the final generation ask for the same ones).
"""

from __future__ import annotations

import hashlib
import json
import threading
import weakref
from dataclasses import dataclass

import numpy as np

from ..poly.system import PolySystem, SystemInfo
from .forms import lower
from .invariant import Layout, basis_coefficients, layout, lower_invariant
from .printer import CppPrinter
from .sources import UnitSpec
from .structure import unit_exponents

__all__ = ["Unit", "lower_unit", "pack_coefficients", "pack_piecewise", "structure_key",
           "unit_of"]

_KEYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # system: {(form, dtype): key}
_EXPONENTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # system: unit exponents
_MEMO_LOCK = threading.Lock()


@dataclass(frozen=True)
class Unit:
    """A lowered structure: its spec, printed body and the slot order of its terms."""

    spec: UnitSpec
    body: tuple[str, ...]
    int_tables: tuple
    order: np.ndarray  # order[slot] = index of the term (outputs concatenated) in that slot
    exponents: tuple[np.ndarray, ...]  # the unit's terms per output
    split: tuple[int, ...] | None = None  # piecewise units: the inputs the grid splits
    used: tuple[int, ...] = ()  # the inputs with a non-zero exponent in some term
    plan: Layout | None = None  # invariant units: slots past the terms are basis coefficients


def _wrap(items: list[str], per_line: int) -> list[str]:
    return [", ".join(items[i:i + per_line]) + "," for i in range(0, len(items), per_line)]


def _exponents(system) -> tuple[np.ndarray, ...]:
    """The exponent tables of the unit of ``system`` (a piecewise one's: its pieces')."""
    if getattr(system, "split_dims", None) is not None:
        return system.pieces[0].exponents
    with _MEMO_LOCK:
        known = _EXPONENTS.get(system)
    if known is None:
        known = unit_exponents(system)
        with _MEMO_LOCK:
            _EXPONENTS[system] = known
    return known


def _filled(system: PolySystem, exponents) -> list[np.ndarray]:
    """The coefficients of ``system`` on the unit's terms (0 for a term it lacks)."""
    terms = []
    for own, coefs, unit in zip(system.exponents, system.coefficients, exponents, strict=True):
        if own.shape == unit.shape and np.array_equal(own, unit):
            terms.append(coefs)
            continue
        have = dict(zip(map(tuple, own.tolist()), coefs, strict=True))
        terms.append(np.array([have.get(tuple(r), 0.0) for r in unit.tolist()]))
    return terms


def _plan(system, exponents, form: str, dtype: str) -> Layout | None:
    """The invariant layout of a non-piecewise system in the ``invariant`` form."""
    if form != "invariant" or getattr(system, "split_dims", None) is not None:
        return None
    return layout(system, dtype, exponents, _filled(system, exponents))


def structure_key(system, form: str, dtype: str) -> tuple[str, bool, Layout | None]:
    """The unit name of ``system`` in ``form`` and ``dtype``, whether it normalises its
    inputs, and its invariant layout (None for other forms)."""
    with _MEMO_LOCK:
        known = _KEYS.get(system, {}).get((form, dtype))
    if known is None:
        known = _structure_key(system, form, dtype)
        with _MEMO_LOCK:
            _KEYS.setdefault(system, {})[form, dtype] = known
    return known


def _structure_key(system, form: str, dtype: str) -> tuple[str, bool, Layout | None]:
    split = getattr(system, "split_dims", None)
    exponents = _exponents(system)
    plan = _plan(system, exponents, form, dtype)
    system = system.pieces[0] if split is not None else system
    normalised = system.is_normalised or split is not None
    key = {"form": form, "dtype": dtype, "inputs": system.n_inputs, "normalised": normalised,
           "exponents": [e.tolist() for e in exponents]}
    if split is not None:
        key["piecewise"] = list(split)
    if plan is not None:
        key["invariant"] = plan.key()
    payload = json.dumps(key, separators=(",", ":"))
    return "u_" + hashlib.sha256(payload.encode()).hexdigest()[:20], normalised, plan


def unit_of(system: PolySystem, form: str, dtype: str) -> str:
    """The name of the unit that evaluates ``system`` in ``form`` and ``dtype``."""
    return structure_key(system, form, dtype)[0]


def lower_unit(name: str, system, form: str, dtype: str, normalised: bool,
               plan: Layout | None = None) -> Unit:
    """Lower the structure of ``system`` (see the module docstring)."""
    split = getattr(system, "split_dims", None)
    exponents = _exponents(system)
    system = system.pieces[0] if split is not None else system
    ids, start = [], 1.0
    for e in exponents:
        ids.append(np.arange(start, start + len(e)))
        start += len(e)
    shape = PolySystem(system.inputs, system.outputs, exponents, tuple(ids), info=SystemInfo(),
                       roles=system.roles)
    if plan is None:
        lowered = lower(shape, form)
        slots = list(range(shape.terms))
    else:  # basis coefficients number on after the terms
        basis, at = [], shape.terms + 1
        for g in plan.groups:
            basis.append(np.arange(at, at + len(g.basis), dtype=float))
            at += len(g.basis)
        lowered = lower_invariant(shape, plan, basis)
        ends = np.cumsum([0, *(len(e) for e in exponents)])
        slots = [i for k in plan.horner for i in range(ends[k], ends[k + 1])]
        slots = sorted(slots) + list(range(shape.terms, at - 1))
    order = np.rint(lowered.coefficients).astype(np.int64) - 1
    if sorted(order.tolist()) != slots:
        raise AssertionError(f"form {form!r} does not give every slot exactly one coefficient")
    cost = lowered.cost
    header = 2 * system.n_inputs if normalised else 0
    spec = UnitSpec(name=name, form=form, dtype=dtype, n_inputs=system.n_inputs,
                    n_outputs=system.n_outputs, normalised=normalised,
                    n_coefficients=header + len(order),
                    terms_per_output=shape.terms_per_output, muls=cost.muls,
                    adds=cost.adds, fmas=cost.fmas)
    tables = tuple({"name": t, "size": len(values), "lines": _wrap([str(v) for v in values], 16)}
                   for t, values in sorted(lowered.int_tables.items()))
    body = tuple(CppPrinter(dtype, "R").statements(lowered.statements))
    used = tuple(i for i in range(system.n_inputs) if any(e[:, i].any() for e in exponents))
    return Unit(spec, body, tables, order, exponents, split, used, plan)


def pack_coefficients(system, unit: Unit) -> np.ndarray:
    """The coefficient block of ``system`` for ``unit``: the input normalisation (offsets,
    reciprocal scales) when the unit has it, then its slots (terms, 0 for a unit term the
    system lacks; an invariant unit's basis coefficients). A piecewise system's block is its
    grid and table (:func:`pack_piecewise`), then a block of each piece."""
    if getattr(system, "split_dims", None) is not None:
        return pack_piecewise(system, [pack_coefficients(p, unit) for p in system.pieces])
    terms = _filled(system, unit.exponents)
    if unit.plan is not None:
        terms += basis_coefficients(system, unit.plan, unit.exponents, terms)
    flat = np.concatenate([*terms, np.zeros(0)])[unit.order]
    if not unit.spec.normalised:
        return flat
    offsets = np.asarray(system.input_offset, dtype=np.float64)
    inv_scales = 1.0 / np.asarray(system.input_scale, dtype=np.float64)
    return np.concatenate([offsets, inv_scales, flat])


def pack_piecewise(system, blocks: list[np.ndarray]) -> np.ndarray:
    """The block of a piecewise unit, for the g inputs it splits: per split input the grid's
    lower bound, cells per unit, last cell index and the table stride (4 g entries); the
    offset of the first piece's block and the number of pieces (2 entries); the table (one
    entry per grid cell, row-major: the index of its piece); then the pieces' blocks, all of
    one length (the unit finds piece p's block at that offset plus p blocks)."""
    if len({len(b) for b in blocks}) != 1:
        raise AssertionError("the pieces of a piecewise unit need blocks of one length")
    split = list(system.split_dims)
    lo, hi = np.asarray(system.lo)[split], np.asarray(system.hi)[split]
    cells = np.asarray(system.cells)[split]
    table = system.table.reshape(tuple(system.cells))
    table = table[tuple(slice(None) if v in split else 0 for v in range(len(system.cells)))]
    strides = np.array([int(np.prod(cells[i + 1:])) for i in range(len(split))], dtype=float)
    header = np.concatenate([lo, cells / (hi - lo), cells - 1.0, strides])
    start = len(header) + 2 + table.size
    return np.concatenate([header, [start, len(blocks)], table.ravel().astype(float),
                           *blocks])
