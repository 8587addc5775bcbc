"""Term-removal passes: coefficient, bound, budget and parity.

Each takes a PolySystem and returns one with fewer terms (the pass and what it removed are
recorded in ``system.info``):

- ``coefficient``: drop terms with |c| < threshold (the seed's first method, a baseline).
- ``bound``: the seed's "smart" removal, drop a term when |c| prod(max|u_i|^e_i) over the input
  domain is below threshold.
- ``budget``: per output, drop the terms with the smallest (disc) bounds while the sum of the
  dropped bounds stays within the budget, so the added error is guaranteed, not judged by eye.
  The budget is a sensor distance (um or px): x and y each get budget / sqrt(2), so the added
  sensor position error is at most the budget; stop-plane outputs get the same millimetres;
  direction outputs get budget / sqrt(2) / EFL (the angle whose lever arm over the focal length
  is that distance).
- ``parity``: drop the terms that rotational (mirror) symmetry forces to zero: outputs whose
  role is x, dx or a stop crossing's x are odd in (x, dx) and even in (y, dy), and the y
  outputs vice versa (roles: :mod:`flaregen.outputs`).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import OptionError
from ..outputs import Role
from ..path import path_events
from ..poly.system import PolySystem
from .bounds import input_domain, term_bounds
from .registry import register_pass

__all__ = ["PRUNE_METHODS", "prune"]

PRUNE_METHODS = ("coefficient", "bound", "budget", "parity")


def _keep(system: PolySystem, masks, description: str, **notes) -> PolySystem:
    exps = [e[m] for e, m in zip(system.exponents, masks, strict=True)]
    coefs = [c[m] for c, m in zip(system.coefficients, masks, strict=True)]
    removed = system.terms - sum(int(m.sum()) for m in masks)
    return system.with_terms(exps, coefs, description, notes={"removed": removed, **notes})


def _coefficient(system: PolySystem, threshold: float) -> PolySystem:
    masks = [np.abs(c) >= threshold for c in system.coefficients]
    return _keep(system, masks, f"coefficient:{threshold:g}")


def _bound(system: PolySystem, threshold: float, lens=None, input_bounds=None) -> PolySystem:
    domain = input_domain(system, lens, input_bounds)
    masks = [term_bounds(e, c, domain, tight=False) >= threshold
             for e, c in zip(system.exponents, system.coefficients, strict=True)]
    return _keep(system, masks, f"bound:{threshold:g}")


def _output_budgets(system: PolySystem, budget_mm: float, lens) -> list[float]:
    """Per output, the share of the budget in its own unit: mm for positions, the angle whose
    lever arm over the EFL is that distance for directions (and incidence cosines), 2 R x mm
    for a rim's squared radius (R its semi-aperture, mm^2), mm over the domain radius for
    the Jacobian."""
    efl = abs(getattr(lens, "efl", math.nan)) if lens is not None else math.nan
    share = budget_mm / math.sqrt(2.0)
    budgets = []
    for spec in system.roles:
        role = None if spec is None else spec.role
        if role in (Role.DX, Role.DY, Role.COS_I):
            if not math.isfinite(efl) or efl == 0.0:
                raise OptionError("budget pruning of direction outputs needs the lens's EFL")
            budgets.append(share / efl)
        elif role is Role.RIM_R2:
            if lens is None:
                raise OptionError("budget pruning of rim outputs needs the lens")
            surface = path_events(lens, system.info.ghost)[spec.index].surface
            budgets.append(2.0 * lens.surfaces[surface].semi_aperture * share)
        elif role is Role.JACOBIAN:
            if lens is None:
                raise OptionError("budget pruning of Jacobian outputs needs the lens")
            budgets.append(share / lens.domain_radius)
        else:
            budgets.append(share)
    return budgets


def _budget(system: PolySystem, budget_mm: float, lens=None, input_bounds=None,
            label: str = "") -> PolySystem:
    domain = input_domain(system, lens, input_bounds)
    masks = []
    for e, c, limit in zip(system.exponents, system.coefficients,
                           _output_budgets(system, budget_mm, lens or system.info.lens),
                           strict=True):
        bounds = term_bounds(e, c, domain, tight=True)
        order = np.argsort(bounds, kind="stable")
        dropped = np.cumsum(bounds[order]) <= limit
        keep = np.ones(len(c), dtype=bool)
        keep[order[dropped]] = False
        masks.append(keep)
    return _keep(system, masks, f"budget:{label or f'{budget_mm * 1e3:g}um'}",
                 budget_mm=budget_mm)


def _parity_masks(system: PolySystem) -> list[np.ndarray]:
    names = system.inputs
    if not {"x", "y", "dx", "dy"} <= set(names):
        raise OptionError(f"parity needs inputs x, y, dx, dy; the system has {names}")
    ix, iy, idx, idy = (names.index(n) for n in ("x", "y", "dx", "dy"))
    masks = []
    for spec, e in zip(system.roles, system.exponents, strict=True):
        odd_x = (e[:, ix] + e[:, idx]) % 2 == 1
        odd_y = (e[:, iy] + e[:, idy]) % 2 == 1
        if spec is not None and spec.is_x_like:
            masks.append(odd_x & ~odd_y)
        elif spec is not None and spec.is_y_like:
            masks.append(odd_y & ~odd_x)
        else:  # even in both (radii, Jacobian diagonals) or unknown: keep every term
            masks.append(np.ones(len(e), dtype=bool))
    return masks


def _parity(system: PolySystem) -> PolySystem:
    masks = _parity_masks(system)
    for name, c, m in zip(system.outputs, system.coefficients, masks, strict=True):
        if len(c) and (~m).any():
            worst = np.abs(c[~m]).max() / max(np.abs(c).max(), 1e-300)
            if worst > 1e-9:
                warnings.warn(f"parity: output {name!r} has a symmetry-violating term of "
                              f"relative size {worst:.2g}; is the lens really rotationally "
                              "symmetric?", stacklevel=3)
    return _keep(system, masks, "parity")


def prune(system: PolySystem, method: str, *, threshold: float | None = None,
          budget_um: float | None = None, budget_px: float | None = None, lens=None,
          input_bounds=None) -> PolySystem:
    """Remove terms by ``method`` (``coefficient``, ``bound``, ``budget`` or ``parity``).

    ``coefficient`` and ``bound`` take ``threshold``; ``budget`` takes ``budget_um`` or
    ``budget_px`` (sensor pixels of the lens); the domain comes from ``lens`` (default: the
    lens the system was built from) or ``input_bounds`` (max |X_i| per raw input).
    """
    lens = lens if lens is not None else system.info.lens
    if method == "coefficient":
        return _coefficient(system, _required(threshold, "threshold", method))
    if method == "bound":
        return _bound(system, _required(threshold, "threshold", method), lens, input_bounds)
    if method == "budget":
        if (budget_um is None) == (budget_px is None):
            raise OptionError("budget pruning needs exactly one of budget_um or budget_px")
        if budget_px is not None:
            if lens is None:
                raise OptionError("a budget in pixels needs the lens (its sensor)")
            value = _nonnegative(budget_px, "budget_px")
            return _budget(system, value * lens.sensor.pixel_mm, lens, input_bounds,
                           label=f"{value:g}px")
        return _budget(system, _nonnegative(budget_um, "budget_um") * 1e-3, lens, input_bounds)
    if method == "parity":
        return _parity(system)
    raise OptionError(f"unknown pruning method {method!r}; accepted: {', '.join(PRUNE_METHODS)}")


def _required(value, name: str, method: str) -> float:
    if value is None:
        raise OptionError(f"{method} pruning needs {name}=")
    return _nonnegative(value, name)


def _nonnegative(value, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise OptionError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def _threshold_option(method: str):
    def parse(value: str) -> dict:
        try:
            return {"threshold": float(value)}
        except ValueError:
            raise OptionError(f"{method}:VALUE needs a number, got {value!r}") from None
    return parse


def _budget_option(value: str) -> dict:
    text = value.strip().lower()
    for unit, key in (("px", "budget_px"), ("um", "budget_um")):
        if text.endswith(unit):
            try:
                return {key: float(text[: -len(unit)])}
            except ValueError:
                break
    raise OptionError(f"budget:VALUE needs a number with px or um, e.g. budget:0.25px; "
                      f"got {value!r}")


@register_pass("coefficient", "coefficient:T drops |c| < T", _threshold_option("coefficient"))
def _coefficient_pass(system, *, lens=None, threshold):
    return prune(system, "coefficient", threshold=threshold, lens=lens)


@register_pass("bound", "bound:T drops terms bounded below T over the domain",
               _threshold_option("bound"))
def _bound_pass(system, *, lens=None, threshold):
    return prune(system, "bound", threshold=threshold, lens=lens)


@register_pass("budget", "budget:0.25px or budget:5um, a guaranteed added error",
               _budget_option)
def _budget_pass(system, *, lens=None, budget_px=None, budget_um=None):
    return prune(system, "budget", budget_px=budget_px, budget_um=budget_um, lens=lens)


@register_pass("parity", "parity drops terms mirror symmetry forces to zero")
def _parity_pass(system, *, lens=None):
    return prune(system, "parity", lens=lens)
