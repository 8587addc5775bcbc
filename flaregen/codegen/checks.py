"""Checks on what reaches generated code: identifiers and floating-point range.

Nothing a user writes is printed into C++ unless it matches the strict identifier grammar
``[A-Za-z_][A-Za-z0-9_]*`` (ASCII, at most 64 characters; the whole string, so a trailing
newline or ``$`` fails). Lens names, file names and descriptions are never printed at all.

A system whose coefficients, or whose monomials over the known input domain, do not fit the
kernel's dtype would silently compute inf or NaN: :func:`check_representable` refuses
coefficients outside the dtype's range and warns about powers of the inputs that overflow.
"""

from __future__ import annotations

import re
import warnings

import numpy as np

from ..errors import OptionError
from ..poly.system import PolySystem

__all__ = ["IDENTIFIER", "RangeWarning", "check_identifier", "check_representable",
           "normalised_bounds"]

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}", re.ASCII)
_FINFO = {"float32": np.finfo(np.float32), "float64": np.finfo(np.float64)}


class RangeWarning(UserWarning):
    """A system may overflow or underflow in the kernel's dtype over its domain."""


def check_identifier(text, what: str) -> str:
    """``text`` if it is a C identifier (see the module docstring); OptionError otherwise."""
    if not isinstance(text, str) or IDENTIFIER.fullmatch(text) is None:
        raise OptionError(f"{what} {text!r} is not accepted: names that reach generated code "
                          "must match [A-Za-z_][A-Za-z0-9_]* (ASCII, at most 64 characters)")
    return text


def check_representable(name: str, system: PolySystem, dtype: str,
                        input_bounds=None) -> None:
    """Refuse coefficients the dtype cannot hold; warn when an input power overflows.

    ``input_bounds`` is the max |raw input| per input (default: the lens domain when the
    system names its lens, else unknown, so only the coefficients are checked).
    """
    info = _FINFO[dtype]
    big, tiny = float(info.max), float(info.tiny)
    for out, coefs in zip(system.outputs, system.coefficients, strict=True):
        mags = np.abs(coefs)
        if len(mags) and mags.max() > big:
            raise OptionError(f"kernel {name!r}, output {out!r}: coefficient {mags.max():.3g} "
                              f"exceeds the largest {dtype} ({big:.3g}); use dtype float64 "
                              "or rescale the inputs")
        lost = (mags > 0) & (mags < tiny)
        if lost.any():
            warnings.warn(f"kernel {name!r}, output {out!r}: {int(lost.sum())} coefficient(s) "
                          f"below the smallest normal {dtype} ({tiny:.3g}) lose precision or "
                          "become 0", RangeWarning, stacklevel=3)
    bounds = normalised_bounds(system, input_bounds)
    if bounds is None:
        return
    degree = system.degree
    with np.errstate(over="ignore"):
        for v, top in enumerate(bounds):
            if top > 1.0 and degree * np.log10(top) > np.log10(big):
                warnings.warn(f"kernel {name!r}: input {system.inputs[v]!r} reaches "
                              f"|u| = {top:.3g} over its domain, and u^{degree} overflows "
                              f"{dtype}; normalise the inputs (refit does) or use float64",
                              RangeWarning, stacklevel=3)


def normalised_bounds(system: PolySystem, input_bounds):
    """Max |u_i| per input over the domain (``input_bounds`` or the lens's), or None."""
    if input_bounds is None and system.info.lens is None:
        return None
    from ..passes.bounds import input_domain

    try:
        return input_domain(system, system.info.lens, input_bounds).maxima
    except OptionError:
        return None
