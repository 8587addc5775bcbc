"""sha256 of files, memoised per process by (path, device, inode, size, mtime).

:func:`file_sha256` hashes a file once per version of it; :func:`remember` records the digest
of a file just written (its writer hashed it already), so that verifying it costs nothing.
"""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import Path

__all__ = ["file_sha256", "remember", "sha256_of"]

_lock = threading.Lock()
_digests: dict[tuple, str] = {}


def _memo(path: Path, st: os.stat_result) -> tuple:
    return (str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def file_sha256(path: Path) -> str:
    """The sha256 of the file ``path``, memoised per (path, inode, size, mtime_ns)."""
    st = os.stat(path)
    with _lock:
        digest = _digests.get(_memo(path, st))
    if digest is None:
        digest = sha256_of(path)
        remember(path, digest, st)
    return digest


def sha256_of(path: Path) -> str:
    """The sha256 of the file ``path``, read now (not memoised)."""
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def remember(path: Path, digest: str, st: os.stat_result | None = None) -> None:
    """Record that the file ``path`` as it is now has the sha256 ``digest``."""
    st = st or os.stat(path)
    with _lock:
        _digests[_memo(path, st)] = digest
