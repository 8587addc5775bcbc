"""``compile``: generate C++ for named systems and build the module in one call."""

from __future__ import annotations

from collections.abc import Mapping

from .build import build
from .build.autoform import resolve_forms
from .codegen import generate
from .poly.system import PolySystem

__all__ = ["compile_systems"]


def compile_systems(systems: Mapping[str, PolySystem], form: str = "horner",
                    dtype: str = "float32", **build_options):
    """``build(generate(systems, form, dtype))``: the imported, cached native module; form
    ``auto`` picks the fastest form per kernel structure (:mod:`flaregen.build.autoform`)."""
    forms, _ = resolve_forms(systems, form, dtype, cache_dir=build_options.get("cache_dir"))
    return build(generate(systems, form=forms, dtype=dtype), **build_options)
