"""Per-process scratch folders in the store's ``tmp/``, cleared once their process died.

Takes the store's ``tmp/`` folder; :func:`scratch_dir` gives this process its own
``tmp/proc-XXXX/`` (staging folders and half-written objects go there), whose ``.owner`` file
it holds an flock on for its lifetime. The lock is taken before the file gets that name, so
no other process sees it unlocked while its owner lives. :func:`sweep` removes every such
folder whose lock it can take (a killed build's leftovers, at the next build) and other
entries older than a limit. flock works across hosts that share a cache, as the store's
key locks do; a pid would not.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
import threading
from pathlib import Path

__all__ = ["remove_entry", "scratch_dir", "sweep"]

OWNER = ".owner"
_held: dict[str, tuple[Path, int]] = {}
_lock = threading.Lock()


def scratch_dir(tmp: Path) -> Path:
    """This process's folder under ``tmp`` (created, and locked, on first use)."""
    with _lock:
        held = _held.get(str(tmp))
        if held is not None and (held[0] / OWNER).exists():
            return held[0]
        if held is not None:  # removed by `flaregen cache clean`: make a new one
            os.close(held[1])
        folder = Path(tempfile.mkdtemp(prefix="proc-", dir=tmp))
        fd, name = tempfile.mkstemp(prefix=".owner-", dir=folder)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.rename(name, folder / OWNER)
        _held[str(tmp)] = (folder, fd)
        return folder


def _owner_gone(folder: Path) -> bool:
    try:
        fd = os.open(folder / OWNER, os.O_RDWR)
    except OSError:
        return False  # being created (or not a scratch folder): the age limit decides
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)
    return True


def remove_entry(entry: Path) -> None:
    """Remove a file, link or folder tree."""
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry)
    else:
        entry.unlink()


def sweep(tmp: Path, limit: float) -> int:
    """Remove the scratch folders of processes that are gone, and the other entries of
    ``tmp`` last modified before the time ``limit``; returns how many were removed."""
    removed = 0
    with contextlib.suppress(OSError):
        for entry in sorted(tmp.iterdir()):
            with contextlib.suppress(OSError):
                mine = any(entry == folder for folder, _ in _held.values())
                scratch = entry.name.startswith("proc-") and (entry / OWNER).exists()
                if mine or not (_owner_gone(entry) if scratch
                                else entry.lstat().st_mtime < limit):
                    continue
                remove_entry(entry)
                removed += 1
    return removed


def _forget() -> None:
    """In a forked child: leave the parent's folders to the parent."""
    for _, fd in _held.values():
        with contextlib.suppress(OSError):
            os.close(fd)
    _held.clear()


os.register_at_fork(after_in_child=_forget)
