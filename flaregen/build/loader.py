"""Import a built extension from its explicit path.

Takes the path of a ``_flaregen_native`` shared library and its cache key; returns the module
object. It uses importlib's extension loader directly: no chdir, no ``sys.path`` edit, and
nothing is left in ``sys.modules``.

Every module defines ``PyInit__flaregen_native``, so the import name must end in
``._flaregen_native``; it is prefixed with a per-key package name
(``flaregen_native_<key>._flaregen_native``) because pybind11 3 caches modules by import name:
under one shared name, importing a second module would re-run its init on the first one's
module object and silently replace the first module's functions.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

__all__ = ["MODULE_NAME", "import_name", "load_extension"]

MODULE_NAME = "_flaregen_native"


def import_name(key: str) -> str:
    """The import name of the module with cache key ``key``."""
    return f"flaregen_native_{key[:32]}.{MODULE_NAME}"


def load_extension(path: Path, key: str) -> ModuleType:
    """Import the extension module in the file ``path`` under :func:`import_name`."""
    name = import_name(key)
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    if sys.modules.get(name) is module:  # single-phase-init extensions register themselves
        del sys.modules[name]
    return module
