"""A disk cache of arrays a render derives from its settings alone (reflectance table rows,
starburst patterns), so that a warm render computes none of them.

:func:`cached_array` takes a kind, the inputs of the computation and the source files of the
code that computes it, and keys the result by the inputs' exact bytes (``repr`` for
non-arrays) and those files' contents, so that a change to either computes it anew. Arrays
live as ``.npy`` blobs of the :class:`~flaregen.store.Store` (the cache folder) under
``arrays/<kind>/``, verified against their sha256 on every read, and in memory for the
process. A damaged file is quarantined with a warning and computed again; a cache that cannot
be written only goes without the file.
"""

from __future__ import annotations

import functools
import hashlib
import io
import threading
from pathlib import Path

import numpy as np

from ..errors import CacheError
from ..store import Store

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


def _load(store: Store | None, kind: str, key: str, dtype) -> np.ndarray | None:
    data = None if store is None else store.get(f"arrays/{kind}", key)
    if data is None:
        return None
    try:
        block = np.load(io.BytesIO(data), allow_pickle=False)
    except (OSError, ValueError):  # sound bytes, but not an array: computed again
        return None
    return block if block.dtype == np.dtype(dtype) else None


def _store() -> Store | None:
    try:
        return Store()
    except CacheError:
        return None


def cached_array(kind: str, parts, compute, sources: tuple[str, ...],
                 dtype=np.float64) -> np.ndarray:
    """``compute()`` as a ``dtype`` array, or the array stored for equal ``parts`` and
    ``sources`` (files of the package, e.g. ``"lens/thinfilm.py"``). Do not modify it."""
    key = _key(tuple(sources), (kind, np.dtype(dtype).str, *parts))
    with _lock:
        if key in _memory:
            return _memory[key]
    store = _store()
    block = _load(store, kind, key, dtype)
    if block is None:
        block = np.ascontiguousarray(compute(), dtype=dtype)
        if store is not None:
            out = io.BytesIO()
            np.save(out, block, allow_pickle=False)
            store.put(f"arrays/{kind}", key, out.getvalue())
    with _lock:
        if len(_memory) >= MEMORY_ARRAYS:
            _memory.clear()
        _memory[key] = block
    return block
