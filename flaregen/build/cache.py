"""The on-disk build cache: layout, locks, atomic publication and verification of entries.

Takes a cache directory (default ``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else
``~/.cache/flaregen``); gives a :class:`Cache` with this layout::

    objects/<key>.o          compiled units, each moved in by os.replace once complete
    objects/<key>.json       the object's sha256, size and compile time (written first)
    sources/<key>/<name>     the text each object was compiled from (compiler messages and
                             logged commands refer to it)
    modules/<key>/           a published module: its kernel library plus manifest.json
    locks/<key>.lock         fcntl.flock locks, one per module or object key; each holds
                             the pid of its last holder
    logs/                    full compiler output of failed runs
    recipes/<hash>.json      recipe -> module key (a lens's kernel set, to skip regenerating)
    refits/<key>.json        refitted coefficients (content-addressed data, see
                             :meth:`Cache.load_blob`), with ``<key>.sha256`` beside each
    forms/<key>.json         the ``auto`` form's choice and timings per kernel structure
                             (:mod:`.autoform`; blobs like refits)
    quarantine/              damaged entries, moved aside for inspection
    tmp/                     staging, a folder per process (cleared once it is gone)

A module directory counts only with a valid manifest (written last, naming the key and the
library's size and sha256) whose library matches it; an object counts only when its
sha256 matches its ``.json``; a recipe only when it names its own hash. Anything else left
by an older flaregen or a killed process is treated as absent; a damaged entry is moved to
``quarantine/`` with a :class:`~flaregen.errors.CacheWarning` and rebuilt. Digests are
memoised per process by (path, inode, size, mtime).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ..errors import CacheError, CacheWarning
from .compiler import env_seconds
from .scratch import remove_entry, scratch_dir
from .scratch import sweep as sweep_scratch

__all__ = ["MANIFEST", "Cache", "Usage", "default_cache_dir", "file_sha256", "lock_timeout"]

MANIFEST = "manifest.json"
_FORMAT = 2  # 2: manifests and object records carry a sha256
_STALE_SECONDS = 24 * 3600
_QUARANTINE_SECONDS = 7 * 24 * 3600
_LOCK_TIMEOUT = 1800.0
_SUBDIRS = ("objects", "sources", "modules", "locks", "logs", "recipes", "refits", "forms",
            "tmp")
_BLOB_KINDS = ("refits", "forms")  # refits; the auto form's timings (autoform)
_HINT = "set FLAREGEN_CACHE to choose another cache folder"

_digest_lock = threading.Lock()
_digests: dict[tuple, str] = {}


def default_cache_dir() -> Path:
    """``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else ``~/.cache/flaregen``."""
    if os.environ.get("FLAREGEN_CACHE"):
        return Path(os.environ["FLAREGEN_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "flaregen"
    return Path.home() / ".cache" / "flaregen"


def lock_timeout() -> float:
    """Seconds to wait for a cache lock: ``FLAREGEN_LOCK_TIMEOUT``, default 1800."""
    return env_seconds("FLAREGEN_LOCK_TIMEOUT", _LOCK_TIMEOUT)


def file_sha256(path: Path) -> str:
    """The sha256 of the file ``path``, memoised per (path, inode, size, mtime_ns)."""
    st = os.stat(path)
    memo = (str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    with _digest_lock:
        digest = _digests.get(memo)
    if digest is None:
        digest = _sha256(path)
        _remember(path, digest, st)
    return digest


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _remember(path: Path, digest: str, st: os.stat_result | None = None) -> None:
    st = st or os.stat(path)
    with _digest_lock:
        _digests[(str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)] = digest


@dataclass(frozen=True)
class Usage:
    """What a cache holds: ``counts`` per kind (modules, objects, recipes, logs, sources,
    quarantine, tmp), ``bytes`` in all, and the oldest and newest entry times (or None)."""

    root: Path
    exists: bool
    bytes: int
    counts: dict[str, int]
    oldest: float | None
    newest: float | None


class Cache:
    """A build cache rooted at ``root`` (its folders created on first use unless
    ``create=False``). Raises CacheError when they cannot be created."""

    def __init__(self, root: str | os.PathLike | None = None, create: bool = True):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()
        if create:
            if self.root.exists() and not self.root.is_dir():
                raise CacheError(f"the build cache {self.root} is not a folder; {_HINT}")
            with self.writing("create the cache folders"):
                for sub in _SUBDIRS:
                    (self.root / sub).mkdir(parents=True, exist_ok=True)

    @contextlib.contextmanager
    def writing(self, what: str) -> Iterator[None]:
        """Turn an OSError in the block into a CacheError naming the cache and ``what``."""
        try:
            yield
        except OSError as exc:
            reason = exc.strerror or str(exc)
            where = f" ({exc.filename})" if exc.filename else ""
            raise CacheError(f"cannot {what} in the build cache {self.root}: {reason}{where}; "
                             f"make it writable, or {_HINT}") from exc

    # --- paths -------------------------------------------------------------------------

    def object_path(self, key: str) -> Path:
        return self.root / "objects" / f"{key}.o"

    def module_dir(self, key: str) -> Path:
        return self.root / "modules" / key

    def recipe_path(self, recipe_hash: str) -> Path:
        return self.root / "recipes" / f"{recipe_hash}.json"

    def lock_path(self, key: str) -> Path:
        return self.root / "locks" / f"{key}.lock"

    def log_path(self, label: str, key: str) -> Path:
        stem = label.rsplit(".", 1)[0]
        return self.root / "logs" / f"{stem}-{key[:16]}.log"

    # --- locking and staging -----------------------------------------------------------

    @contextlib.contextmanager
    def lock(self, key: str, timeout: float | None = None) -> Iterator[None]:
        """Hold an exclusive lock on ``key`` across processes (and threads); CacheError
        naming the lock file and its holder after ``timeout`` s (default
        :func:`lock_timeout`)."""
        path = self.lock_path(key)
        wait = lock_timeout() if timeout is None else timeout
        fd = self._acquire(path, wait)
        if fd is None:
            raise CacheError(f"timed out after {wait:g} s waiting for the cache lock {path} "
                             f"(held by {_holder(path)}); end that process if it is stuck, "
                             "or set FLAREGEN_LOCK_TIMEOUT (seconds) to wait longer")
        try:
            yield
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def try_lock(self, key: str) -> Iterator[bool]:
        """Lock ``key`` if it is free now; yields False (holding nothing) if it is not. The
        lock file is removed on release when ``key`` has no module or object left."""
        path = self.lock_path(key)
        fd = self._acquire(path, 0.0)
        try:
            yield fd is not None
        finally:
            if fd is not None:
                if not self.module_dir(key).exists() and not self.object_path(key).exists():
                    with contextlib.suppress(OSError):
                        path.unlink()  # safe: waiters re-check the inode they locked
                os.close(fd)

    def _acquire(self, path: Path, timeout: float) -> int | None:
        """A descriptor holding the flock of ``path``, or None after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        delay = 0.005
        while True:
            with self.writing(f"open the lock file {path.name}"):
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
            os.close(fd)  # removed by `cache clean` while we waited: lock the new file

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
        """This process's folder under ``tmp/`` (see :mod:`flaregen.build.scratch`)."""
        return scratch_dir(self.root / "tmp")

    def sweep(self, max_age: float = _STALE_SECONDS) -> None:
        """Remove what processes that died left in ``tmp/`` (killed builds), other staging
        entries older than ``max_age`` seconds, and quarantined entries older than a week."""
        sweep_scratch(self.root / "tmp", time.time() - max_age)
        _remove_older(self.root / "quarantine", time.time() - _QUARANTINE_SECONDS)

    # --- objects and sources -----------------------------------------------------------

    def write_source(self, key: str, files: list[tuple[str, str]]) -> Path:
        """Write a unit's files to ``sources/<key>/`` (atomically each); returns the dir."""
        folder = self.root / "sources" / key
        with self.writing("write the sources of a unit"):
            folder.mkdir(exist_ok=True)
            for name, text in files:
                target = folder / name
                if target.is_file() and target.read_text() == text:
                    continue
                fd, tmp = tempfile.mkstemp(prefix=f"{name}.", dir=self.scratch())
                with os.fdopen(fd, "w") as handle:
                    handle.write(text)
                os.replace(tmp, target)
        return folder

    def new_object_path(self, key: str) -> Path:
        """A unique temporary path for compiling ``key`` (then :meth:`store_object`)."""
        with self.writing("create a temporary object file"):
            fd, tmp = tempfile.mkstemp(prefix=f"{key[:16]}-", suffix=".o",
                                       dir=self.scratch())
        os.close(fd)
        return Path(tmp)

    def store_object(self, tmp: Path, key: str, seconds: float | None = None) -> Path:
        """Move a complete object into ``objects/`` atomically, after its record (sha256,
        size, compile time) in a ``.json`` beside it."""
        target = self.object_path(key)
        digest = _sha256(tmp)
        record = {"format": _FORMAT, "sha256": digest, "size": tmp.stat().st_size,
                  "compile_seconds": seconds}
        with self.writing("store a compiled object"):
            scratch = Path(str(tmp) + ".json")
            scratch.write_text(json.dumps(record))
            os.replace(scratch, target.with_suffix(".json"))
            os.replace(tmp, target)
        _remember(target, digest)
        return target

    def object_ok(self, key: str) -> bool:
        """True when the object ``key`` is present and matches its recorded sha256."""
        return self._object_problem(key) == ""

    def heal_object(self, key: str) -> str | None:
        """Quarantine the object ``key`` if it is damaged (call with its lock held); returns
        the warning issued, or None."""
        problem = self._object_problem(key)
        if not problem:
            return None
        obj = self.object_path(key)
        return self._quarantine([obj, obj.with_suffix(".json")], problem, warn=False)

    def _object_problem(self, key: str) -> str | None:
        """What is wrong with the object ``key``: an empty string if nothing, None if it is
        absent or unrecorded (rebuilt silently), else a description of the damage."""
        obj = self.object_path(key)
        try:
            size = obj.stat().st_size
            record = json.loads(obj.with_suffix(".json").read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            return f"unreadable record ({exc})"
        if not isinstance(record, dict) or record.get("format") != _FORMAT:
            return None
        if size != record.get("size"):
            return f"{size} bytes where {record.get('size')} were recorded"
        try:
            digest = file_sha256(obj)
        except OSError as exc:
            return f"unreadable ({exc})"
        return "" if digest == record.get("sha256") else "content differs from its sha256"

    def object_seconds(self, key: str) -> float | None:
        """How long the object ``key`` took to compile, if recorded."""
        try:
            return float(json.loads(self.object_path(key).with_suffix(".json").read_text())[
                "compile_seconds"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    # --- data blobs (refits) ------------------------------------------------------------

    def blob_path(self, kind: str, key: str) -> Path:
        if kind not in _BLOB_KINDS or not key.isalnum():
            raise CacheError(f"no cache entry kind {kind!r} with key {key!r}")
        return self.root / kind / f"{key}.json"

    def store_blob(self, kind: str, key: str, data: bytes) -> None:
        """Store ``data`` under ``kind/key`` atomically, its sha256 written first beside it
        (only a warning if the cache is read-only: the caller has the data)."""
        target = self.blob_path(kind, key)
        try:
            for path, payload in ((target.with_suffix(".sha256"),
                                   hashlib.sha256(data).hexdigest().encode()), (target, data)):
                fd, tmp = tempfile.mkstemp(prefix=f"{key[:16]}-", dir=self.scratch())
                with os.fdopen(fd, "wb") as handle:
                    handle.write(payload)
                os.replace(tmp, path)
        except OSError as exc:
            warnings.warn(f"cannot store a {kind} entry in the build cache {self.root}: "
                          f"{exc.strerror or exc}", CacheWarning, stacklevel=2)

    def load_blob(self, kind: str, key: str) -> bytes | None:
        """The data stored under ``kind/key``, or None when absent; an entry that does not
        match its recorded sha256 is quarantined with a warning (and None returned, so the
        caller recomputes and stores it again)."""
        target = self.blob_path(kind, key)
        try:
            data = target.read_bytes()
            recorded = target.with_suffix(".sha256").read_text().strip()
        except FileNotFoundError:
            return None
        except OSError as exc:
            self._quarantine([target, target.with_suffix(".sha256")], f"unreadable ({exc})")
            return None
        if hashlib.sha256(data).hexdigest() != recorded:
            self._quarantine([target, target.with_suffix(".sha256")],
                             "content differs from its sha256")
            return None
        return data

    # --- recipes -----------------------------------------------------------------------

    def recipe_module(self, recipe_hash: str) -> str | None:
        """The module key recorded for a recipe, or None. A file that does not name its own
        recipe hash (e.g. copied over another) is quarantined with a warning."""
        path = self.recipe_path(recipe_hash)
        try:
            record = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            self._quarantine([path], f"unreadable ({exc})")
            return None
        if not isinstance(record, dict) or "recipe" not in record:
            return None  # written by an older flaregen: rebuilt and rewritten
        if record["recipe"] != recipe_hash or not isinstance(record.get("module"), str):
            self._quarantine([path], "it records another recipe")
            return None
        return record["module"]

    def record_recipe(self, recipe_hash: str, module_key: str) -> None:
        """Remember that a recipe builds the module ``module_key`` (atomic write; only a
        warning if the cache is read-only, since the module itself was found)."""
        folder = self.root / "recipes"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=recipe_hash[:16], suffix=".json", dir=folder)
            with os.fdopen(fd, "w") as f:
                json.dump({"recipe": recipe_hash, "module": module_key}, f)
            os.replace(tmp, self.recipe_path(recipe_hash))
        except OSError as exc:
            warnings.warn(f"cannot record a recipe in the build cache {self.root}: "
                          f"{exc.strerror or exc}", CacheWarning, stacklevel=2)

    # --- modules -----------------------------------------------------------------------

    def published(self, key: str, heal: bool = False) -> Path | None:
        """The kernel library file of the published module ``key``, or None if there is no valid
        one (no directory, no or unreadable manifest, wrong key, missing file, or a size or
        sha256 that differs from the manifest's). With ``heal`` (only with the key's lock
        held), a damaged module is quarantined with a warning."""
        so, problem = self._check_module(key)
        if problem and heal:
            self._quarantine([self.module_dir(key)], problem)
        return so

    def _check_module(self, key: str) -> tuple[Path | None, str | None]:
        folder = self.module_dir(key)
        if not folder.is_dir():
            return None, None
        try:
            manifest = json.loads((folder / MANIFEST).read_text())
            if manifest.get("format") != _FORMAT:
                return None, None  # from an older flaregen: replaced silently
            name = manifest["module"]
            if manifest["key"] != key or Path(name).name != name:
                return None, "its manifest names another module"
            so = folder / name
            if so.stat().st_size != manifest["size"]:
                return None, f"{so.name} has {so.stat().st_size} bytes, not {manifest['size']}"
            if file_sha256(so) != manifest["sha256"]:
                return None, f"{so.name} differs from its sha256"
        except FileNotFoundError as exc:
            return None, f"{Path(exc.filename or '?').name} is missing"
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            return None, f"unreadable manifest ({type(exc).__name__}: {exc})"
        return so, None

    def manifest(self, key: str) -> dict | None:
        """The manifest of the published module ``key``, or None."""
        if self.published(key) is None:
            return None
        return json.loads((self.module_dir(key) / MANIFEST).read_text())

    def unpublish(self, key: str, so: Path, reason: str | None = None) -> None:
        """Remove the published module ``key`` if it is still the one at ``so`` (takes the
        key's lock: do not call while holding it); with a ``reason``, quarantine it with a
        warning that gives the reason instead."""
        with self.lock(key):
            if self.published(key) == so:
                if reason is None:
                    self._discard(self.module_dir(key))
                else:
                    self._quarantine([self.module_dir(key)], reason)

    def publish(self, stage: Path, key: str, so_name: str, manifest: dict) -> Path:
        """Write the manifest into ``stage`` (last), then rename ``stage`` to ``modules/<key>``.

        An invalid directory already there is replaced; a valid one wins and ``stage`` is
        left for the caller to discard. Returns the published library file.
        """
        so = stage / so_name
        digest = _sha256(so)
        record = {**manifest, "format": _FORMAT, "key": key, "module": so_name,
                  "size": so.stat().st_size, "sha256": digest}
        target = self.module_dir(key)
        with self.writing("publish a module"):
            (stage / MANIFEST).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
            existing = self.published(key)
            if existing is not None:
                return existing
            if target.exists():
                self._discard(target)
            try:
                os.rename(stage, target)
            except OSError:
                existing = self.published(key)
                if existing is None:
                    raise
                return existing
        _remember(target / so_name, digest)
        return target / so_name

    # --- removal -----------------------------------------------------------------------

    def _discard(self, path: Path) -> None:
        """Move ``path`` out of the way atomically, then delete it."""
        grave = Path(tempfile.mkdtemp(prefix="discard-", dir=self.scratch()))
        os.rename(path, grave / path.name)
        shutil.rmtree(grave, ignore_errors=True)

    def _quarantine(self, paths: list[Path], problem: str, warn: bool = True) -> str:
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

    def usage(self) -> Usage:
        """Sizes, counts and ages of what the cache holds (reads only)."""
        counts = {"modules": _count(self.root / "modules", "*"),
                  "objects": _count(self.root / "objects", "*.o"),
                  "recipes": _count(self.root / "recipes", "*.json"),
                  "refits": _count(self.root / "refits", "*.json"),
                  "forms": _count(self.root / "forms", "*.json"),
                  "logs": _count(self.root / "logs", "*.log"),
                  "sources": _count(self.root / "sources", "*"),
                  "quarantine": _count(self.root / "quarantine", "*"),
                  "tmp": _count(self.root / "tmp", "*")}
        times = [t for kind, pattern in (("modules", "*"), ("objects", "*.o"),
                                         ("recipes", "*.json"))
                 for t in _mtimes(self.root / kind, pattern)]
        return Usage(self.root, self.root.is_dir(), _tree_bytes(self.root), counts,
                     min(times, default=None), max(times, default=None))

    def clean(self, older_than: float | None = None) -> dict[str, int]:
        """Remove entries (all, or those last written more than ``older_than`` seconds
        ago), each under its key's lock: a module or object being built is kept and counted
        as ``busy``. Returns the counts removed per kind, ``busy`` and ``bytes`` freed."""
        limit = time.time() - older_than if older_than is not None else float("inf")
        before = _tree_bytes(self.root)
        done = {"modules": 0, "objects": 0, "sources": 0, "recipes": 0, "refits": 0,
                "forms": 0, "logs": 0, "quarantine": 0, "busy": 0}
        with self.writing("clean"):
            for folder in _old(self.root / "modules", "*", limit):
                self._clean_key(folder.name, done, "modules",
                                lambda f=folder: self._discard(f))
            for obj in _old(self.root / "objects", "*.o", limit):
                self._clean_key(obj.stem, done, "objects",
                                lambda key=obj.stem: self._remove_object(key))
            for folder in _old(self.root / "sources", "*", limit):
                if not self.object_path(folder.name).exists():  # a unit that failed
                    self._clean_key(folder.name, done, "sources",
                                    lambda f=folder: shutil.rmtree(f, ignore_errors=True))
            for kind, pattern in (("recipes", "*.json"), ("refits", "*.json"),
                                  ("forms", "*.json"), ("logs", "*.log")):
                for path in _old(self.root / kind, pattern, limit):
                    path.unlink(missing_ok=True)
                    path.with_suffix(".sha256").unlink(missing_ok=True)
                    done[kind] += 1
            done["quarantine"] = _remove_older(self.root / "quarantine", limit)
            sweep_scratch(self.root / "tmp", min(limit, time.time() - 3600))
            for lock in sorted((self.root / "locks").glob("*.lock")):
                with self.try_lock(lock.stem):
                    pass  # removes the lock files of keys left without entries
        done["bytes"] = max(0, before - _tree_bytes(self.root))
        return done

    def _clean_key(self, key: str, done: dict[str, int], kind: str, remove) -> None:
        with self.try_lock(key) as free:
            if free:
                remove()
                done[kind] += 1
            else:
                done["busy"] += 1

    def _remove_object(self, key: str) -> None:
        obj = self.object_path(key)
        obj.unlink(missing_ok=True)  # first: the entry is absent from here on
        obj.with_suffix(".json").unlink(missing_ok=True)
        shutil.rmtree(self.root / "sources" / key, ignore_errors=True)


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


def _holder(path: Path) -> str:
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


def _remove_older(folder: Path, limit: float) -> int:
    """Remove the entries of ``folder`` last modified before ``limit``; returns how many."""
    removed = 0
    for entry in _old(folder, "*", limit):
        with contextlib.suppress(OSError):
            remove_entry(entry)
            removed += 1
    return removed


def _old(folder: Path, pattern: str, limit: float) -> list[Path]:
    """Entries of ``folder`` matching ``pattern`` last modified before ``limit``."""
    found = []
    with contextlib.suppress(OSError):
        for entry in sorted(folder.glob(pattern)):
            with contextlib.suppress(OSError):
                if entry.lstat().st_mtime < limit:
                    found.append(entry)
    return found


def _count(folder: Path, pattern: str) -> int:
    return len(_old(folder, pattern, float("inf")))


def _mtimes(folder: Path, pattern: str) -> list[float]:
    times = []
    for entry in _old(folder, pattern, float("inf")):
        with contextlib.suppress(OSError):
            times.append(entry.lstat().st_mtime)
    return times


def _tree_bytes(root: Path) -> int:
    total = 0
    for folder, _, names in os.walk(root):
        for name in names:
            with contextlib.suppress(OSError):
                total += os.lstat(os.path.join(folder, name)).st_size
    return total
