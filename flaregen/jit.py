"""``compile``: generate C++ for named systems and build the module in one call."""

from __future__ import annotations

from collections.abc import Mapping

from .build import build
from .codegen import generate
from .poly.system import PolySystem

__all__ = ["compile_systems"]


def compile_systems(systems: Mapping[str, PolySystem], form: str = "horner",
                    dtype: str = "float32", **build_options):
    """``build(generate(systems, form, dtype))``: the imported, cached native module."""
    return build(generate(systems, form=form, dtype=dtype), **build_options)
