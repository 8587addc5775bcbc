"""Lazy package exports (PEP 562): a package names its public API without importing it.

:func:`lazy_exports` takes the package's ``__name__`` and a table ``name -> (module,
attribute)`` (modules relative to the package) and returns the ``__getattr__`` and ``__dir__``
the package assigns: a name is imported from its module on first use and kept, and a
subpackage or module is imported on first attribute access. So ``import flaregen.cli`` or
``import flaregen.render.plan_schema`` imports only what it needs.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec

__all__ = ["lazy_exports"]


def lazy_exports(package: str, table: dict[str, tuple[str, str]]):
    """``(__getattr__, __dir__)`` for ``package`` exporting ``table`` lazily."""
    import sys

    def __getattr__(name: str):
        if name in table:
            module, attribute = table[name]
            value = getattr(import_module(f".{module}", package), attribute)
        elif not name.startswith("_") and find_spec(f"{package}.{name}") is not None:
            value = import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *table})

    return __getattr__, __dir__
