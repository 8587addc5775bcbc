"""Baking: fix one input of a system at a value and return the reduced system.

Takes a PolySystem, an input name and a raw value (e.g. ``lambda`` = 550 nm, or ``y`` per image
row as the seed did); returns the system without that input, whose terms are the original terms
with u_v^e replaced by its value (terms that coincide afterwards are summed). Exact: the baked
system equals the original evaluated with the input held at that value, to rounding.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..errors import OptionError
from ..poly.system import PolySystem
from .registry import register_pass

__all__ = ["bake"]


def bake(system: PolySystem, input_name: str, value: float) -> PolySystem:
    """Fix input ``input_name`` at the raw ``value``."""
    if input_name not in system.inputs:
        raise OptionError(f"cannot bake {input_name!r}: inputs are {', '.join(system.inputs)}")
    v = float(value)
    if not math.isfinite(v):
        raise OptionError(f"bake value must be finite, got {value!r}")
    i = system.inputs.index(input_name)
    u = (v - system.input_offset[i]) / system.input_scale[i]
    keep_cols = [j for j in range(system.n_inputs) if j != i]
    exps = [e[:, keep_cols] for e in system.exponents]
    coefs = [c * u ** e[:, i].astype(float) for c, e in zip(system.coefficients,
                                                             system.exponents, strict=True)]
    info = system.info
    if input_name == "lambda":
        info = replace(info, wavelength_nm=v)
    return system.with_terms(
        exps, coefs, f"bake:{input_name}={v:g}", info=info,
        inputs=tuple(system.inputs[j] for j in keep_cols),
        input_offset=tuple(system.input_offset[j] for j in keep_cols),
        input_scale=tuple(system.input_scale[j] for j in keep_cols))


def _bake_option(value: str) -> dict:
    name, sep, number = value.partition("=")
    try:
        if not sep:
            raise ValueError
        return {"input_name": name.strip(), "value": float(number)}
    except ValueError:
        raise OptionError(f"bake:INPUT=VALUE expected, e.g. bake:lambda=550; got {value!r}") \
            from None


@register_pass("bake", "bake:lambda=550 fixes an input at a value", _bake_option)
def _bake_pass(system, *, lens=None, input_name, value):
    return bake(system, input_name, value)
