"""The build cache: compiled objects, published modules and recipes, on the store.

Takes a cache directory (default ``FLAREGEN_CACHE``, else ``$XDG_CACHE_HOME/flaregen``, else
``~/.cache/flaregen``); gives a :class:`Cache`, a :class:`~flaregen.store.Store` (locks,
staging, blobs such as ``refits/``, quarantine, cleaning) with these entries of its own::

    objects/<key>.o          compiled units, each moved in by os.replace once complete
    objects/<key>.json       the object's sha256, size and compile time (written first)
    sources/<key>/<name>     the text each object was compiled from (compiler messages and
                             logged commands refer to it)
    modules/<key>/           a published module: its kernel library plus manifest.json
    logs/                    full compiler output of failed runs
    recipes/<hash>.json      recipe -> module key (a lens's kernel set, to skip regenerating)
    forms/<key>.json         a blob: the ``auto`` form's choice and timings per kernel
                             structure (:mod:`.autoform`)

A module directory counts only with a valid manifest (written last, naming the key and the
library's size and sha256) whose library matches it; an object counts only when its
sha256 matches its ``.json``; a recipe only when it names its own hash. Anything else left
by an older flaregen or a killed process is treated as absent; a damaged entry is moved to
``quarantine/`` with a :class:`~flaregen.errors.CacheWarning` and rebuilt. A module's folder,
an object's record and a recipe get their time updated when they are found, so that
:meth:`~flaregen.store.Store.clean` removes the least recently used first.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import ClassVar

from ..errors import CacheWarning
from ..store import (
    Entry,
    Store,
    file_sha256,
    last_use,
    remember,
    sha256_of,
    touch,
)

__all__ = ["MANIFEST", "Cache"]

MANIFEST = "manifest.json"
_FORMAT = 2  # 2: manifests and object records carry a sha256


class Cache(Store):
    """A build cache rooted at ``root`` (its folders created on first use unless
    ``create=False``). Raises CacheError when they cannot be created."""

    NAME = "build cache"
    SUBDIRS = ("objects", "sources", "modules", "locks", "logs", "recipes", "refits", "tmp")
    BLOBS: ClassVar[dict[str, str]] = {**Store.BLOBS, "forms": ".json"}

    # --- paths -------------------------------------------------------------------------

    def object_path(self, key: str) -> Path:
        return self.root / "objects" / f"{key}.o"

    def module_dir(self, key: str) -> Path:
        return self.root / "modules" / key

    def recipe_path(self, recipe_hash: str) -> Path:
        return self.root / "recipes" / f"{recipe_hash}.json"

    def log_path(self, label: str, key: str) -> Path:
        stem = label.rsplit(".", 1)[0]
        return self.root / "logs" / f"{stem}-{key[:16]}.log"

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
        digest = sha256_of(tmp)
        record = {"format": _FORMAT, "sha256": digest, "size": tmp.stat().st_size,
                  "compile_seconds": seconds}
        with self.writing("store a compiled object"):
            scratch = Path(str(tmp) + ".json")
            scratch.write_text(json.dumps(record))
            os.replace(scratch, target.with_suffix(".json"))
            os.replace(tmp, target)
        remember(target, digest)
        return target

    def object_ok(self, key: str) -> bool:
        """True when the object ``key`` is present and matches its recorded sha256."""
        if self._object_problem(key) != "":
            return False
        touch(self.object_path(key).with_suffix(".json"))  # not the .o: its time keys the
        return True  # memoised digest

    def heal_object(self, key: str) -> str | None:
        """Quarantine the object ``key`` if it is damaged (call with its lock held); returns
        the warning issued, or None."""
        problem = self._object_problem(key)
        if not problem:
            return None
        obj = self.object_path(key)
        return self.quarantine([obj, obj.with_suffix(".json")], problem, warn=False)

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
            self.quarantine([path], f"unreadable ({exc})")
            return None
        if not isinstance(record, dict) or "recipe" not in record:
            return None  # written by an older flaregen: rebuilt and rewritten
        if record["recipe"] != recipe_hash or not isinstance(record.get("module"), str):
            self.quarantine([path], "it records another recipe")
            return None
        touch(path)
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
            self.quarantine([self.module_dir(key)], problem)
        if so is not None:
            touch(so.parent)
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
                    self.discard(self.module_dir(key))
                else:
                    self.quarantine([self.module_dir(key)], reason)

    def publish(self, stage: Path, key: str, so_name: str, manifest: dict) -> Path:
        """Write the manifest into ``stage`` (last), then rename ``stage`` to ``modules/<key>``.

        An invalid directory already there is replaced; a valid one wins and ``stage`` is
        left for the caller to discard. Returns the published library file.
        """
        so = stage / so_name
        digest = sha256_of(so)
        record = {**manifest, "format": _FORMAT, "key": key, "module": so_name,
                  "size": so.stat().st_size, "sha256": digest}
        target = self.module_dir(key)
        with self.writing("publish a module"):
            (stage / MANIFEST).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
            existing = self.published(key)
            if existing is not None:
                return existing
            if target.exists():
                self.discard(target)
            try:
                os.rename(stage, target)
            except OSError:
                existing = self.published(key)
                if existing is None:
                    raise
                return existing
        remember(target / so_name, digest)
        return target / so_name

    # --- maintenance -------------------------------------------------------------------

    def entries(self) -> list[Entry]:
        """The store's blobs, and modules, objects (with their sources), the sources of
        units that failed, recipes and logs."""
        found = super().entries()
        objects: dict[str, list[Path]] = {}
        for path in _listing(self.root / "objects"):
            objects.setdefault(path.name.split(".", 1)[0], []).append(path)
        for key, files in objects.items():
            files.sort(key=lambda p: p.suffix != ".o")  # the object first: then it is absent
            sources = self.root / "sources" / key
            paths = (*files, sources) if sources.is_dir() else tuple(files)
            found.append(Entry("objects", paths, last_use(files), key))
        for folder in _listing(self.root / "sources"):
            if folder.name not in objects:
                found.append(Entry("sources", (folder,), last_use([folder]), folder.name))
        for folder in _listing(self.root / "modules"):
            found.append(Entry("modules", (folder,), last_use([folder]), folder.name))
        for kind in ("recipes", "logs"):
            found.extend(Entry(kind, (path,), last_use([path]), None)
                         for path in _listing(self.root / kind))
        return found


def _listing(folder: Path) -> list[Path]:
    with contextlib.suppress(OSError):
        return sorted(folder.iterdir())
    return []

