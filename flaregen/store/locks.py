"""File locks across processes and hosts: fcntl.flock on ``locks/<name>.lock`` files.

:func:`acquire` takes the lock of a file (waiting up to a timeout) and writes this process's
pid into it, so that a waiter that gives up can name the holder (:func:`holder`). A lock file
may be removed while nobody holds it: a waiter that then gets the lock of a removed file
notices (the path names another inode, or none) and locks the new file instead.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from ..errors import OptionError

__all__ = ["acquire", "env_seconds", "holder", "lock_timeout"]

_LOCK_TIMEOUT = 1800.0


def env_seconds(name: str, default: float) -> float:
    """A positive number of seconds from the environment variable ``name`` (else
    ``default``); OptionError naming the variable for anything else."""
    value = os.environ.get(name, "").strip()
    if not value:
        return default
    try:
        seconds = float(value)
    except ValueError:
        seconds = -1.0
    if not seconds > 0:
        raise OptionError(f"{name}={value!r}: expected a number of seconds > 0")
    return seconds


def lock_timeout() -> float:
    """Seconds to wait for a cache lock: ``FLAREGEN_LOCK_TIMEOUT``, default 1800."""
    return env_seconds("FLAREGEN_LOCK_TIMEOUT", _LOCK_TIMEOUT)


def acquire(path: Path, timeout: float) -> int | None:
    """A descriptor holding the flock of ``path`` (created if needed), or None after
    ``timeout`` s. OSError if the file cannot be opened."""
    deadline = time.monotonic() + timeout
    delay = 0.005
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            while not _try_flock(fd):
                if time.monotonic() >= deadline:
                    os.close(fd)
                    return None
                time.sleep(delay)
                delay = min(2 * delay, 0.2)
            if _is_current(fd, path):
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # removed by a clean while we waited: lock the new file


def holder(path: Path) -> str:
    """Who holds the lock file ``path``: its recorded pid, and whether it is running."""
    try:
        pid = int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return "an unknown process"
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return f"pid {pid}, which is no longer running"
    except PermissionError:
        pass
    return f"pid {pid}"


def _try_flock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _is_current(fd: int, path: Path) -> bool:
    """True when ``fd`` is still the file at ``path`` (not removed or replaced)."""
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False
