"""The deflate level of flaregen's zip-compressed EXRs.

OpenEXR writes ``zip`` files at deflate level 4 by default; its Python binding has no option
for the level, but the library's C API sets the process's default
(``exr_set_default_zip_compression_level``, ``openexr.h``) and the binding's module exports it.
:func:`zip_level` sets :data:`ZIP_LEVEL` for the ``with`` block and restores the level it found;
where the symbols cannot be found it changes nothing. The level only trades file size for time:
the pixels read back are the same. Measured on a warm default render (1920 x 1080 float RGB):
level 1 takes 0.25 CPU-s instead of 0.35 for a 3 % larger file (19.06 MB instead of 18.50).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import threading

__all__ = ["ZIP_LEVEL", "zip_level"]

ZIP_LEVEL = 1
_lock = threading.Lock()
_users = 0      # blocks inside zip_level now (threads may write EXRs at once) ...
_found = -1     # ... and the level the first of them found, restored by the last


@functools.cache
def _level_functions(path: str):
    """The C API's (get, put) of the process's default level, or None where the library
    does not export them."""
    try:
        lib = ctypes.CDLL(path)
        get = lib.exr_get_default_zip_compression_level
        put = lib.exr_set_default_zip_compression_level
    except (OSError, AttributeError, TypeError):
        return None
    get.restype = put.restype = None
    get.argtypes, put.argtypes = [ctypes.POINTER(ctypes.c_int)], [ctypes.c_int]
    return get, put


@contextlib.contextmanager
def zip_level(binding, level: int = ZIP_LEVEL):
    """Within the block, OpenEXR (the module ``binding``) deflates zip files at ``level``;
    the level found before the first of concurrent blocks is restored after the last."""
    global _users, _found
    functions = _level_functions(str(getattr(binding, "__file__", "")))
    if functions is None:
        yield
        return
    get, put = functions
    with _lock:
        if _users == 0:
            found = ctypes.c_int(-1)
            get(ctypes.byref(found))
            _found = found.value
        _users += 1
        put(level)
    try:
        yield
    finally:
        with _lock:
            _users -= 1
            if _users == 0:
                put(_found)
