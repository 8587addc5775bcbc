"""Lens files as bytes or text: only a regular file (no FIFO, directory or device) of at most
:data:`MAX_FILE_BYTES`, opened without blocking; text is UTF-8 (a byte-order mark dropped).
Every problem is a :class:`~flaregen.errors.LensSpecError` naming the file."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ...errors import LensSpecError

__all__ = ["MAX_FILE_BYTES", "read_bytes", "read_text"]

MAX_FILE_BYTES = 10 * 1024 * 1024


def _read_regular(fd: int, path: Path) -> bytes:
    """Up to MAX_FILE_BYTES + 1 bytes of the open file ``fd`` if it is a regular file."""
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        raise LensSpecError(f"{path}: not a regular file (a directory, FIFO or device); a "
                            "lens file must be a regular file")
    if info.st_size > MAX_FILE_BYTES:
        raise LensSpecError(f"{path}: {info.st_size} bytes; a lens file may have at most "
                            f"{MAX_FILE_BYTES} bytes")
    try:
        with os.fdopen(fd, "rb", closefd=False) as handle:
            return handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise LensSpecError(f"{path}: cannot read: {exc}") from None


def read_bytes(path: Path, missing: str = "") -> bytes:
    """The bytes of a regular file of at most MAX_FILE_BYTES; ``missing`` is added to the
    message of a file that does not exist.

    Opens without blocking (a FIFO would otherwise wait for a writer) and checks the opened
    file itself, so that a FIFO, directory or device is refused rather than read.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise LensSpecError(f"{path}: no such file{missing}") from None
    except (OSError, ValueError) as exc:
        raise LensSpecError(f"{path}: cannot read: {exc}") from None
    try:
        raw = _read_regular(fd, path)
    finally:
        os.close(fd)
    if len(raw) > MAX_FILE_BYTES:
        raise LensSpecError(f"{path}: more than {MAX_FILE_BYTES} bytes; too large for a lens")
    return raw


def read_text(path: Path, missing: str = "") -> str:
    """The UTF-8 text of a lens file (see :func:`read_bytes`)."""
    raw = read_bytes(path, missing)
    try:
        return raw.decode("utf-8-sig")  # a leading byte-order mark is dropped
    except UnicodeDecodeError as exc:
        raise LensSpecError(f"{path}: not UTF-8 text: {exc}") from None
