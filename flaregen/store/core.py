"""The store: a cache folder of verified entries, safe for many processes at once.

Takes a folder (default ``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else
``~/.cache/flaregen``); gives a :class:`Store` that holds

    <kind>/<key><suffix>     content-addressed blobs (bytes), e.g. ``refits/<key>.json``,
    <kind>/<key>.sha256      with the sha256 of each written first beside it
    locks/<name>.lock        fcntl.flock locks, one per key; each holds the pid of its holder
    quarantine/              damaged entries, moved aside for inspection (kept a week)
    tmp/                     staging, a folder per process (cleared once it is gone)

A blob counts only when its bytes match the sha256 beside it. One without that file (written
by an older flaregen, or by a process killed between the two renames) is absent, never read;
one that differs from it is moved to ``quarantine/`` with a
:class:`~flaregen.errors.CacheWarning`, and the caller computes it again. Each write goes to
``tmp/`` first and is renamed into place under the key's lock, so two writers leave one
complete pair. A read that finds a blob updates its time, which :meth:`Store.clean` takes
as its last use: cleaning removes the least recently used entries first.

Subclasses (the build cache, :class:`flaregen.build.cache.Cache`) add their own kinds of
entry by extending :attr:`Store.SUBDIRS` and :meth:`Store.entries`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import tempfile
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from ..errors import CacheError, CacheWarning, OptionError
from .locks import acquire, holder, lock_timeout
from .scratch import remove_entry, scratch_dir
from .scratch import sweep as sweep_scratch

__all__ = ["Entry", "Store", "Usage", "default_cache_dir", "last_use", "touch"]

_STALE_SECONDS = 24 * 3600
_QUARANTINE_SECONDS = 7 * 24 * 3600
_KIND = re.compile(r"[a-z]+(/[a-z0-9_]+)?")
_HINT = "set FLAREGEN_CACHE to choose another cache folder"


def default_cache_dir() -> Path:
    """``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else ``~/.cache/flaregen``."""
    if os.environ.get("FLAREGEN_CACHE"):
        return Path(os.environ["FLAREGEN_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "flaregen"
    return Path.home() / ".cache" / "flaregen"


@dataclass(frozen=True)
class Entry:
    """One removable entry: its ``kind`` (the count it is reported under), its ``paths``
    (removed in this order; folders are moved aside first), the time of its last use, and
    the lock a removal takes (None: none)."""

    kind: str
    paths: tuple[Path, ...]
    used: float
    lock: str | None


@dataclass(frozen=True)
class Usage:
    """What a cache holds: ``counts`` per kind (the store's folders, ``quarantine`` and
    ``tmp``), ``bytes`` in all, and the oldest and newest last use (or None)."""

    root: Path
    exists: bool
    bytes: int
    counts: dict[str, int]
    oldest: float | None
    newest: float | None


class Store:
    """A store rooted at ``root`` (its folders created on first use unless
    ``create=False``). Raises CacheError when they cannot be created."""

    NAME = "cache"
    SUBDIRS: tuple[str, ...] = ("locks", "tmp")
    BLOBS: ClassVar[dict[str, str]] = {"refits": ".json", "arrays": ".npy"}  # kind -> suffix

    def __init__(self, root: str | os.PathLike | None = None, create: bool = True):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()
        if create:
            if self.root.exists() and not self.root.is_dir():
                raise CacheError(f"the {self.NAME} {self.root} is not a folder; {_HINT}")
            with self.writing("create the cache folders"):
                for sub in self.SUBDIRS:
                    (self.root / sub).mkdir(parents=True, exist_ok=True)

    @contextlib.contextmanager
    def writing(self, what: str) -> Iterator[None]:
        """Turn an OSError in the block into a CacheError naming the cache and ``what``."""
        try:
            yield
        except OSError as exc:
            reason = exc.strerror or str(exc)
            where = f" ({exc.filename})" if exc.filename else ""
            raise CacheError(f"cannot {what} in the {self.NAME} {self.root}: {reason}{where}; "
                             f"make it writable, or {_HINT}") from exc

    # --- locks and staging -------------------------------------------------------------

    def lock_path(self, name: str) -> Path:
        return self.root / "locks" / f"{name}.lock"

    @contextlib.contextmanager
    def lock(self, name: str, timeout: float | None = None) -> Iterator[None]:
        """Hold an exclusive lock on ``name`` across processes (and threads); CacheError
        naming the lock file and its holder after ``timeout`` s (default
        :func:`~flaregen.store.lock_timeout`)."""
        path = self.lock_path(name)
        wait = lock_timeout() if timeout is None else timeout
        with self.writing(f"open the lock file {path.name}"):
            fd = acquire(path, wait)
        if fd is None:
            raise CacheError(f"timed out after {wait:g} s waiting for the cache lock {path} "
                             f"(held by {holder(path)}); end that process if it is stuck, "
                             "or set FLAREGEN_LOCK_TIMEOUT (seconds) to wait longer")
        try:
            yield
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def try_lock(self, name: str) -> Iterator[bool]:
        """Lock ``name`` if it is free now; yields False (holding nothing) if it is not. The
        lock file is removed on release (safe: waiters re-check the file they locked)."""
        path = self.lock_path(name)
        with self.writing(f"open the lock file {path.name}"):
            fd = acquire(path, 0.0)
        try:
            yield fd is not None
        finally:
            if fd is not None:
                with contextlib.suppress(OSError):
                    path.unlink()
                os.close(fd)

    @contextlib.contextmanager
    def staging(self, prefix: str) -> Iterator[Path]:
        """A fresh directory under ``tmp/``, removed afterwards unless it was published."""
        with self.writing("create a staging folder"):
            path = Path(tempfile.mkdtemp(prefix=f"{prefix}-", dir=self.scratch()))
        try:
            yield path
        finally:
            shutil.rmtree(path, ignore_errors=True)

    def scratch(self) -> Path:
        """This process's folder under ``tmp/`` (see :mod:`flaregen.store.scratch`)."""
        return scratch_dir(self.root / "tmp")

    def sweep(self, max_age: float = _STALE_SECONDS) -> None:
        """Remove what processes that died left in ``tmp/`` (killed builds), other staging
        entries older than ``max_age`` seconds, and quarantined entries older than a week."""
        sweep_scratch(self.root / "tmp", time.time() - max_age)
        _remove_older(self.root / "quarantine", time.time() - _QUARANTINE_SECONDS)

    # --- blobs -------------------------------------------------------------------------

    def blob_path(self, kind: str, key: str) -> Path:
        """Where the blob ``kind/key`` lives; CacheError for an unknown kind or a key that
        is not alphanumeric."""
        top = kind.split("/", 1)[0]
        if not _KIND.fullmatch(kind) or top not in self.BLOBS or not key.isalnum():
            raise CacheError(f"no cache entry kind {kind!r} with key {key!r} (kinds: "
                             f"{', '.join(sorted(self.BLOBS))}[/name], keys: [A-Za-z0-9]+)")
        return self.root / kind / f"{key}{self.BLOBS[top]}"

    def put(self, kind: str, key: str, data: bytes) -> bool:
        """Store ``data`` as the blob ``kind/key``: its sha256 first, then the bytes, each
        renamed into place from ``tmp/`` under the key's lock. Returns False (after a
        warning) if the cache cannot be written: the caller has the data anyway."""
        target = self.blob_path(kind, key)
        digest = hashlib.sha256(data).hexdigest().encode()
        try:
            with self.writing(f"store a {kind} entry"):
                target.parent.mkdir(parents=True, exist_ok=True)
            with self.lock(_blob_lock(kind, key)), self.writing(f"store a {kind} entry"):
                for path, payload in ((_sidecar(target), digest), (target, data)):
                    fd, tmp = tempfile.mkstemp(prefix=f"{key[:16]}-", dir=self.scratch())
                    with os.fdopen(fd, "wb") as handle:
                        handle.write(payload)
                    os.replace(tmp, path)
        except CacheError as exc:
            warnings.warn(str(exc), CacheWarning, stacklevel=2)
            return False
        return True

    def get(self, kind: str, key: str) -> bytes | None:
        """The bytes of the blob ``kind/key``, or None when it is absent. A blob that does
        not match its sha256 (checked again under its lock, in case a writer was between
        its two renames) is quarantined with a warning, and None returned."""
        target = self.blob_path(kind, key)
        data, problem = _read_blob(target)
        if problem:
            with contextlib.ExitStack() as held:
                with contextlib.suppress(CacheError):  # read-only: judge what is there
                    held.enter_context(self.lock(_blob_lock(kind, key)))
                data, problem = _read_blob(target)
                if problem:
                    self.quarantine([target, _sidecar(target)], problem)
                    return None
        if data is not None:
            touch(target)
        return data

    # --- removal -----------------------------------------------------------------------

    def discard(self, path: Path) -> None:
        """Move ``path`` out of the way atomically, then delete it."""
        grave = Path(tempfile.mkdtemp(prefix="discard-", dir=self.scratch()))
        os.rename(path, grave / path.name)
        shutil.rmtree(grave, ignore_errors=True)

    def quarantine(self, paths: list[Path], problem: str, warn: bool = True) -> str:
        """Move ``paths`` (the first is the entry) into one folder under ``quarantine/``;
        returns the warning's text, also issued unless ``warn`` is False."""
        entry = paths[0]
        try:
            folder = self.root / "quarantine"
            folder.mkdir(exist_ok=True)
            grave = Path(tempfile.mkdtemp(prefix=f"{entry.parent.name}-{entry.name[:16]}-",
                                         dir=folder))
            for path in paths:
                with contextlib.suppress(FileNotFoundError):
                    os.rename(path, grave / path.name)
            fate = f"moved to {grave}"
        except OSError as exc:
            fate = f"ignored (cannot move it: {exc.strerror or exc})"
        message = f"damaged cache entry {entry} ({problem}): {fate}; rebuilding it"
        if warn:
            warnings.warn(message, CacheWarning, stacklevel=3)
        return message

    # --- maintenance -------------------------------------------------------------------

    def entries(self) -> list[Entry]:
        """Every removable entry: here the blobs, files grouped by key (with whatever an
        older flaregen left under the same key)."""
        found = []
        for top, suffix in self.BLOBS.items():
            for folder, _, names in os.walk(self.root / top):
                groups: dict[str, list[str]] = {}
                for name in sorted(names):
                    groups.setdefault(name.split(".", 1)[0], []).append(name)
                kind = Path(folder).relative_to(self.root).as_posix()
                for key, group in groups.items():
                    group.sort(key=lambda n: not n.endswith(suffix))  # the data goes first
                    paths = tuple(Path(folder) / n for n in group)
                    found.append(Entry(top, paths, last_use(paths), _blob_lock(kind, key)))
        return found

    def usage(self) -> Usage:
        """Sizes, counts and ages of what the cache holds (reads only)."""
        counts = dict.fromkeys((*self.SUBDIRS, *self.BLOBS, "quarantine"), 0)
        counts.pop("locks", None)
        times = []
        for entry in self.entries():
            times.append(entry.used)
            for top in {p.relative_to(self.root).parts[0] for p in entry.paths}:
                counts[top] = counts.get(top, 0) + 1
        for top in ("quarantine", "tmp"):
            counts[top] = _count(self.root / top)
        return Usage(self.root, self.root.is_dir(), _tree_bytes(self.root), counts,
                     min(times, default=None), max(times, default=None))

    def clean(self, older_than: float | None = None,
              max_bytes: int | None = None) -> dict[str, int]:
        """Remove entries, least recently used first: those last used more than
        ``older_than`` seconds ago, then more until the entries take at most ``max_bytes``
        (neither given: all). Each is removed under its lock: one being written is kept
        and counted as ``busy``. Returns the counts removed per kind, ``busy`` and
        ``bytes`` freed."""
        for name, value in (("older_than", older_than), ("max_bytes", max_bytes)):
            if value is not None and not (isinstance(value, int | float) and value >= 0):
                raise OptionError(f"{name}={value!r}: expected a number >= 0 or None")
        now = time.time()
        if older_than is None and max_bytes is None:
            limit = float("inf")
        else:
            limit = now - older_than if older_than is not None else float("-inf")
        before = _tree_bytes(self.root)
        done = dict.fromkeys((*self.SUBDIRS, *self.BLOBS, "quarantine", "busy"), 0)
        for sub in ("locks", "tmp"):
            done.pop(sub, None)
        with self.writing("clean"):
            entries = sorted(self.entries(), key=lambda e: e.used)
            total = sum(_bytes(e.paths) for e in entries) if max_bytes is not None else 0
            for entry in entries:
                if entry.used >= limit and (max_bytes is None or total <= max_bytes):
                    break
                if max_bytes is not None:
                    total -= _bytes(entry.paths)
                counted = entry.kind if self._remove(entry) else "busy"
                done[counted] = done.get(counted, 0) + 1
            done["quarantine"] = _remove_older(self.root / "quarantine", min(limit, now))
            sweep_scratch(self.root / "tmp", min(limit, now - 3600))
            for lock in sorted((self.root / "locks").glob("*.lock")):
                with self.try_lock(lock.stem):
                    pass  # removes the lock files of keys nobody holds
        done["bytes"] = max(0, before - _tree_bytes(self.root))
        return done

    def _remove(self, entry: Entry) -> bool:
        """Remove ``entry`` (under its lock, if it has one); False if that lock is held."""
        with contextlib.ExitStack() as stack:
            if entry.lock is not None and not stack.enter_context(self.try_lock(entry.lock)):
                return False
            for path in entry.paths:
                if path.is_dir() and not path.is_symlink():
                    with contextlib.suppress(FileNotFoundError):
                        self.discard(path)
                else:
                    path.unlink(missing_ok=True)
        return True


def _sidecar(target: Path) -> Path:
    return target.with_suffix(".sha256")


def _blob_lock(kind: str, key: str) -> str:
    return f"{kind.replace('/', '-')}-{key}"


def _read_blob(target: Path) -> tuple[bytes | None, str | None]:
    """(data, None) for a sound blob, (None, None) for an absent one, (None, problem) for
    a damaged one."""
    try:
        data = target.read_bytes()
        recorded = _sidecar(target).read_text().strip()
    except FileNotFoundError:
        return None, None
    except OSError as exc:
        return None, f"unreadable ({exc})"
    if hashlib.sha256(data).hexdigest() != recorded:
        return None, "content differs from its sha256"
    return data, None


def touch(path: Path) -> None:
    """Mark ``path`` used now (its mtime; nothing if the cache is read-only)."""
    with contextlib.suppress(OSError):
        os.utime(path)


def last_use(paths) -> float:
    """The latest mtime of ``paths`` (0 if none can be read): an entry's last use."""
    times = [0.0]
    for path in paths:
        with contextlib.suppress(OSError):
            times.append(path.lstat().st_mtime)
    return max(times)


def _bytes(paths) -> int:
    return sum(_tree_bytes(p) if p.is_dir() else _size(p) for p in paths)


def _size(path: Path) -> int:
    try:
        return path.lstat().st_size
    except OSError:
        return 0


def _remove_older(folder: Path, limit: float) -> int:
    """Remove the entries of ``folder`` last modified before ``limit``; returns how many."""
    removed = 0
    with contextlib.suppress(OSError):
        for entry in sorted(folder.iterdir()):
            with contextlib.suppress(OSError):
                if entry.lstat().st_mtime < limit:
                    remove_entry(entry)
                    removed += 1
    return removed


def _count(folder: Path) -> int:
    with contextlib.suppress(OSError):
        return sum(1 for _ in folder.iterdir())
    return 0


def _tree_bytes(root: Path) -> int:
    total = 0
    for folder, _, names in os.walk(root):
        for name in names:
            with contextlib.suppress(OSError):
                total += os.lstat(os.path.join(folder, name)).st_size
    return total
