"""A disk cache of arrays a render derives from its settings alone (reflectance table rows,
starburst patterns), so that a warm render computes none of them.

:func:`cached_array` takes a kind, the inputs of the computation and the source files of the
code that computes it, and keys the result by the inputs' exact bytes (``repr`` for
non-arrays) and those files' contents, so that a change to either computes it anew. Arrays
live as ``.npy`` files under ``<cache>/arrays/<kind>/`` (the build cache's folder, see
:func:`flaregen.build.cache.default_cache_dir`), written by atomic rename, and in memory for
the process. A file that cannot be read or written is computed again, never trusted or fatal.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import tempfile
import threading
from pathlib import Path

import numpy as np

__all__ = ["cached_array"]

_memory: dict[str, np.ndarray] = {}
_lock = threading.Lock()
MEMORY_ARRAYS = 256
PACKAGE = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=16)
def _code_digest(sources: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for name in sources:
        h.update((PACKAGE / name).read_bytes())
    return h.hexdigest()


def _key(sources: tuple[str, ...], parts) -> str:
    h = hashlib.sha256(_code_digest(sources).encode())
    for part in parts:
        data = part.tobytes() if isinstance(part, np.ndarray) else repr(part).encode()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:40]


def _folder(kind: str) -> Path:
    from ..build.cache import default_cache_dir

    return default_cache_dir() / "arrays" / kind


def cached_array(kind: str, parts, compute, sources: tuple[str, ...],
                 dtype=np.float64) -> np.ndarray:
    """``compute()`` as a ``dtype`` array, or the array stored for equal ``parts`` and
    ``sources`` (files of the package, e.g. ``"lens/thinfilm.py"``). Do not modify it."""
    key = _key(tuple(sources), (kind, np.dtype(dtype).str, *parts))
    with _lock:
        if key in _memory:
            return _memory[key]
    path = _folder(kind) / f"{key}.npy"
    block = None
    with contextlib.suppress(OSError, ValueError):
        block = np.load(path, allow_pickle=False)
    if block is None or block.dtype != np.dtype(dtype):
        block = np.ascontiguousarray(compute(), dtype=dtype)
        with contextlib.suppress(OSError):
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    np.save(f, block, allow_pickle=False)
                os.replace(tmp, path)
            finally:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
    with _lock:
        if len(_memory) >= MEMORY_ARRAYS:
            _memory.clear()
        _memory[key] = block
    return block
