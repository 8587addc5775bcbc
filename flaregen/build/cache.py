"""The on-disk build cache: layout, locks, atomic publication and validation of modules.

Takes a cache directory (default ``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else
``~/.cache/flaregen``); gives a :class:`Cache` with this layout::

    objects/<key>.o          compiled units, each moved in by os.replace once complete
    sources/<key>/<name>     the text each object was compiled from (compiler messages and
                             logged commands refer to it)
    modules/<key>/           a published module: the extension plus manifest.json
    locks/<key>.lock         fcntl.flock locks, one per module or object key
    logs/                    full compiler output of failed runs
    recipes/<hash>.json      recipe -> module key (a lens's kernel set, to skip regenerating)
    tmp/                     staging; entries older than a day are swept

A module directory counts only with a valid manifest (written last, naming the key and the
extension's size); anything else, e.g. left by a killed process, is treated as absent.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

__all__ = ["MANIFEST", "Cache", "default_cache_dir"]

MANIFEST = "manifest.json"
_FORMAT = 1
_STALE_SECONDS = 24 * 3600


def default_cache_dir() -> Path:
    """``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else ``~/.cache/flaregen``."""
    if os.environ.get("FLAREGEN_CACHE"):
        return Path(os.environ["FLAREGEN_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "flaregen"
    return Path.home() / ".cache" / "flaregen"


class Cache:
    """A build cache rooted at ``root`` (created on first use)."""

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()
        for sub in ("objects", "sources", "modules", "locks", "logs", "tmp"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    # --- paths -------------------------------------------------------------------------

    def object_path(self, key: str) -> Path:
        return self.root / "objects" / f"{key}.o"

    def module_dir(self, key: str) -> Path:
        return self.root / "modules" / key

    def log_path(self, label: str, key: str) -> Path:
        stem = label.rsplit(".", 1)[0]
        return self.root / "logs" / f"{stem}-{key[:16]}.log"

    # --- locking and staging -----------------------------------------------------------

    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Hold an exclusive lock on ``key`` across processes (and threads)."""
        with open(self.root / "locks" / f"{key}.lock", "a") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    @contextlib.contextmanager
    def staging(self, prefix: str) -> Iterator[Path]:
        """A fresh directory under ``tmp/``, removed afterwards unless it was published."""
        path = Path(tempfile.mkdtemp(prefix=f"{prefix}-", dir=self.root / "tmp"))
        try:
            yield path
        finally:
            shutil.rmtree(path, ignore_errors=True)

    def sweep(self, max_age: float = _STALE_SECONDS) -> None:
        """Remove staging entries older than ``max_age`` seconds (left by killed builds)."""
        limit = time.time() - max_age
        for entry in (self.root / "tmp").iterdir():
            with contextlib.suppress(OSError):
                if entry.lstat().st_mtime < limit:
                    if entry.is_dir() and not entry.is_symlink():
                        shutil.rmtree(entry, ignore_errors=True)
                    else:
                        entry.unlink()

    # --- objects and sources -----------------------------------------------------------

    def write_source(self, key: str, files: list[tuple[str, str]]) -> Path:
        """Write a unit's files to ``sources/<key>/`` (atomically each); returns the dir."""
        folder = self.root / "sources" / key
        folder.mkdir(exist_ok=True)
        for name, text in files:
            target = folder / name
            if target.is_file() and target.read_text() == text:
                continue
            fd, tmp = tempfile.mkstemp(prefix=f"{name}.", dir=self.root / "tmp")
            with os.fdopen(fd, "w") as handle:
                handle.write(text)
            os.replace(tmp, target)
        return folder

    def new_object_path(self, key: str) -> Path:
        """A unique temporary path for compiling ``key`` (then :meth:`store_object`)."""
        fd, tmp = tempfile.mkstemp(prefix=f"{key[:16]}-", suffix=".o", dir=self.root / "tmp")
        os.close(fd)
        return Path(tmp)

    def store_object(self, tmp: Path, key: str, seconds: float | None = None) -> Path:
        """Move a complete object into ``objects/`` atomically (with its compile time in a
        small ``.json`` beside it, written first)."""
        target = self.object_path(key)
        if seconds is not None:
            info = target.with_suffix(".json")
            scratch = Path(str(tmp) + ".json")
            scratch.write_text(json.dumps({"compile_seconds": seconds}))
            os.replace(scratch, info)
        os.replace(tmp, target)
        return target

    def object_seconds(self, key: str) -> float | None:
        """How long the object ``key`` took to compile, if recorded."""
        try:
            return float(json.loads(self.object_path(key).with_suffix(".json").read_text())[
                "compile_seconds"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    # --- recipes -----------------------------------------------------------------------

    def recipe_module(self, recipe_hash: str) -> str | None:
        """The module key recorded for a recipe, or None."""
        try:
            return str(json.loads((self.root / "recipes" / f"{recipe_hash}.json").read_text())[
                "module"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def record_recipe(self, recipe_hash: str, module_key: str) -> None:
        """Remember that a recipe builds the module ``module_key`` (atomic write)."""
        folder = self.root / "recipes"
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=recipe_hash[:16], suffix=".json", dir=folder)
        with os.fdopen(fd, "w") as f:
            json.dump({"module": module_key}, f)
        os.replace(tmp, folder / f"{recipe_hash}.json")

    # --- modules -----------------------------------------------------------------------

    def published(self, key: str) -> Path | None:
        """The extension file of the published module ``key``, or None if there is no valid
        one (no directory, no or unreadable manifest, wrong key, missing or truncated file)."""
        folder = self.module_dir(key)
        try:
            manifest = json.loads((folder / MANIFEST).read_text())
            so = folder / manifest["module"]
            valid = (manifest["format"] == _FORMAT and manifest["key"] == key
                     and Path(manifest["module"]).name == manifest["module"]
                     and so.stat().st_size == manifest["size"])
        except (OSError, ValueError, KeyError, TypeError):
            return None
        return so if valid else None

    def manifest(self, key: str) -> dict | None:
        """The manifest of the published module ``key``, or None."""
        if self.published(key) is None:
            return None
        return json.loads((self.module_dir(key) / MANIFEST).read_text())

    def unpublish(self, key: str, so: Path) -> None:
        """Remove the published module ``key`` if it is still the one at ``so`` (takes the
        key's lock: do not call while holding it)."""
        with self.lock(key):
            if self.published(key) == so:
                self._discard(self.module_dir(key))

    def publish(self, stage: Path, key: str, so_name: str, manifest: dict) -> Path:
        """Write the manifest into ``stage`` (last), then rename ``stage`` to ``modules/<key>``.

        An invalid directory already there is replaced; a valid one wins and ``stage`` is
        left for the caller to discard. Returns the published extension file.
        """
        record = {**manifest, "format": _FORMAT, "key": key, "module": so_name,
                  "size": (stage / so_name).stat().st_size}
        (stage / MANIFEST).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
        target = self.module_dir(key)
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
        return target / so_name

    def _discard(self, path: Path) -> None:
        """Move ``path`` out of the way atomically, then delete it."""
        grave = Path(tempfile.mkdtemp(prefix="discard-", dir=self.root / "tmp"))
        os.rename(path, grave / path.name)
        shutil.rmtree(grave, ignore_errors=True)
