"""Bounds of polynomial terms over a system's input domain.

Takes a system and its lens (or explicit per-input bounds); returns, per term, an upper bound
of |c * prod u^e| over the domain. Inputs are recognised by name: ``x, y`` range over the
domain disc (``Lens.domain_radius``), ``dx, dy`` over the direction disc
|(dx, dy)| <= sin(field), ``lambda`` over 440-660 nm; the bounds apply to the normalised
variables u = (X - offset) / scale.

Two bounds: the ``box`` bound prod(max|u_i|^e_i) (the seed's), and the ``disc`` bound that
uses max over x^2 + y^2 <= r^2 of |x|^p |y|^q = r^(p+q) sqrt(p^p q^q / (p+q)^(p+q)) for the
position and direction pairs: both are rigorous, the disc bound is tighter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..domain import SPECTRAL_RANGE_NM
from ..errors import OptionError
from ..poly.system import PolySystem

__all__ = ["InputDomain", "input_domain", "term_bounds"]


@dataclass(frozen=True)
class InputDomain:
    """Max |u_i| per normalised input, and the input pairs bounded jointly by a disc."""

    maxima: tuple[float, ...]
    discs: tuple[tuple[int, int], ...] = ()


def input_domain(system: PolySystem, lens=None,
                 input_bounds: Sequence[float] | None = None) -> InputDomain:
    """The domain of ``system``'s normalised inputs (from ``lens`` or ``input_bounds``, the
    max |X_i| of each raw input)."""
    lens = lens if lens is not None else system.info.lens
    names = system.inputs
    offs, scales = np.array(system.input_offset), np.abs(np.array(system.input_scale))
    if input_bounds is not None:
        raw = np.asarray(input_bounds, dtype=float)
        if raw.shape != (len(names),):
            raise OptionError(f"input_bounds needs {len(names)} values for {names}")
        return InputDomain(tuple((raw + np.abs(offs)) / scales))
    if lens is None:
        raise OptionError("this pass needs the input domain: give lens= (or input_bounds= "
                          "for a system that no lens describes)")
    maxima = []
    for i, name in enumerate(names):
        if name in ("x", "y"):
            maxima.append((lens.domain_radius + abs(offs[i])) / scales[i])
        elif name in ("dx", "dy"):
            maxima.append((lens.field_sine + abs(offs[i])) / scales[i])
        elif name == "lambda":
            lo, hi = SPECTRAL_RANGE_NM
            maxima.append(max(abs(lo - offs[i]), abs(hi - offs[i])) / scales[i])
        else:
            raise OptionError(f"no domain known for input {name!r}; give input_bounds=")
    discs = []
    for a, b in (("x", "y"), ("dx", "dy")):
        if a in names and b in names:
            ia, ib = names.index(a), names.index(b)
            if offs[ia] == offs[ib] == 0.0 and scales[ia] == scales[ib]:
                discs.append((ia, ib))
    return InputDomain(tuple(maxima), tuple(discs))


def _disc_factor(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """sqrt(p^p q^q / (p+q)^(p+q)) with 0^0 = 1."""
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.where(p > 0, p * np.log(np.maximum(p, 1)), 0.0) + \
            np.where(q > 0, q * np.log(np.maximum(q, 1)), 0.0) - \
            np.where(p + q > 0, (p + q) * np.log(np.maximum(p + q, 1)), 0.0)
    return np.exp(0.5 * logs)


def term_bounds(exps: np.ndarray, coefs: np.ndarray, domain: InputDomain,
                tight: bool = True) -> np.ndarray:
    """Upper bound of |c * prod u^e| over the domain for each term (rows of ``exps``)."""
    maxima = np.asarray(domain.maxima)
    bound = np.abs(coefs) * np.prod(maxima[None, :] ** exps, axis=1)
    if tight:
        for a, b in domain.discs:
            bound = bound * _disc_factor(exps[:, a].astype(float), exps[:, b].astype(float))
    return bound
