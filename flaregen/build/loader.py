"""Open a kernel library from its explicit path, through the prebuilt core.

Takes the path of a linked kernel library; returns the core's ``KernelLibrary`` over it,
which holds the library open (``dlopen`` with ``RTLD_LOCAL``, so that the libraries of several
modules live side by side in one process) for as long as it lives. The core checks the
library's ABI stamp before it calls anything in it: a library stamped for another ABI version
or kernel header raises :class:`AbiRefused`; one that does not load at all (e.g. an undefined
symbol) raises ImportError.
"""

from __future__ import annotations

from pathlib import Path

from .core import core

__all__ = ["LIBRARY_NAME", "AbiRefused", "empty_library", "load_library"]

LIBRARY_NAME = "flaregen_kernels.so"


class AbiRefused(Exception):
    """A kernel library built for another ABI or core: refused, never called."""


def load_library(path: Path):
    """The core's ``KernelLibrary`` over the kernel library in the file ``path``."""
    native = core()
    try:
        return native.KernelLibrary(str(path))
    except native.KernelAbiError as exc:
        raise AbiRefused(str(exc)) from None


def empty_library():
    """A ``KernelLibrary`` without kernels (for renders whose jobs run the exact tracer)."""
    return core().KernelLibrary()
