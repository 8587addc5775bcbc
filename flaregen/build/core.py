"""The renderer core: the compiled extension ``flaregen._core`` that ``pip install`` builds.

The core (``cpp_runtime/bindings.cpp`` and the renderer headers, built by CMake through
scikit-build-core) depends on no lens: it opens the kernel libraries that the build stage
compiles at run time. :func:`core` imports it once per process and checks that it was built
from the C++ sources of the runtime folder as they are now (:func:`source_digest`, which
``cpp_runtime/CMakeLists.txt`` computes the same way and compiles in); a missing core, or an
editable install whose ``cpp_runtime/`` changed since it was built, raises
:class:`~flaregen.errors.CoreError` saying what to run. :func:`abi_stamp` gives the kernel
ABI (``FG_ABI_VERSION`` and the sha256 of ``flaregen_kernel.h``) that kernel libraries are
stamped with and that the core checks before it calls anything in one.
"""

from __future__ import annotations

import hashlib
import re
import threading
from pathlib import Path
from types import ModuleType

from ..errors import CoreError
from ..resources import runtime_dir as default_runtime_dir

__all__ = ["KERNEL_HEADER", "abi_stamp", "core", "source_digest"]

KERNEL_HEADER = "flaregen_kernel.h"
_SOURCE_SUFFIXES = (".h", ".hpp", ".cpp")
_BUILD_FILE = "CMakeLists.txt"
_VERSION = re.compile(r"^#define FG_ABI_VERSION (\d+)$", re.MULTILINE)

_lock = threading.Lock()
_checked: ModuleType | None = None


def core() -> ModuleType:
    """The imported, checked core extension; CoreError if it is missing or stale."""
    global _checked
    with _lock:
        if _checked is None:
            _checked = _import_checked()
        return _checked


def _import_checked() -> ModuleType:
    try:
        from .. import _core
    except ImportError as exc:
        raise CoreError(f"the renderer core flaregen._core is not built ({exc}); "
                        f"{_rebuild_hint('build')}") from None
    runtime = default_runtime_dir()
    if getattr(_core, "SOURCE_DIGEST", None) != source_digest(runtime):
        raise CoreError(f"the renderer core {_core.__file__} was built from other C++ "
                        f"sources than those in {runtime} (changed since it was installed); "
                        f"{_rebuild_hint('rebuild')}")
    return _core


def _rebuild_hint(verb: str) -> str:
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "pyproject.toml").is_file() and (checkout / "cpp_runtime").is_dir():
        return f"run `pip install -e {checkout}` to {verb} it (needs a C++ compiler)"
    return f"reinstall flaregen with pip to {verb} it (needs a C++ compiler)"


def source_digest(runtime: Path) -> str:
    """The digest of the core's sources in ``runtime``: every ``*.h``, ``*.hpp`` and ``*.cpp``
    file and ``CMakeLists.txt``, one ``name sha256`` line each, sorted by name."""
    names = sorted([p.name for p in runtime.iterdir()
                    if p.suffix in _SOURCE_SUFFIXES and p.is_file()] + [_BUILD_FILE])
    listing = "".join(f"{name} {_sha(runtime / name)}\n" for name in names
                      if (runtime / name).is_file())
    return hashlib.sha256(listing.encode()).hexdigest()


def abi_stamp(runtime: Path) -> tuple[int, str]:
    """(ABI version, sha256 of the kernel header) of the runtime folder ``runtime``."""
    header = runtime / KERNEL_HEADER
    found = _VERSION.search(header.read_text())
    if found is None:
        raise CoreError(f"{header} defines no FG_ABI_VERSION; the runtime folder is damaged: "
                        f"{_rebuild_hint('reinstall')}")
    return int(found.group(1)), _sha(header)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
