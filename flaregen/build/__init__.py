"""Build stage: generated C++ sources in, a loaded native :class:`Module` out.

:func:`build` takes :class:`~flaregen.codegen.sources.GeneratedSources` (its ``.cpp`` units)
and compiles them, with an ABI stamp, into a plain C-ABI kernel library
(``cpp_runtime/flaregen_kernel.h``) through a content-addressed cache (see :mod:`.cache`):
keys first (:mod:`.signature`, no compiler run), then a published library if there is one
(checked against its sha256), else a locked build of the missing objects in parallel
(:mod:`.objects`), a link, an atomic publish; the prebuilt core (:mod:`.core`, built by
``pip install``) then opens the library by path (:mod:`.loader`). A damaged entry, or a
library stamped for another ABI (refused by the core, never called), is quarantined and
rebuilt. No pybind11 code is compiled here.
Environment: ``FLAREGEN_CXX`` / ``CXX`` (compiler), ``FLAREGEN_CXXFLAGS`` (extra flags),
``FLAREGEN_CACHE`` (cache directory), ``FLAREGEN_LOCK_TIMEOUT`` and
``FLAREGEN_COMPILE_TIMEOUT`` (seconds).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

from .._version import __version__
from ..errors import CacheError, CompilationError, CoreError, InputError, OptionError
from ..resources import runtime_dir as default_runtime_dir
from .cache import Cache
from .compiler import Compiler, find_compiler, link_shared, portable_flags, requested_flags
from .core import abi_stamp, core
from .loader import LIBRARY_NAME, AbiRefused, empty_library, load_library
from .module import KernelInfo, Module
from .objects import ProgressFn, compile_units
from .signature import KERNEL_HEADERS, BuildPlan, plan_build

__all__ = ["KernelInfo", "Module", "build", "build_counts", "build_recipe", "compile_seconds",
           "load_published", "no_kernels"]

_loaded: dict[str, Module] = {}
_loaded_lock = threading.Lock()
_counts = {"derived": 0, "compiled": 0}


def build_counts() -> dict[str, int]:
    """What this process has built so far: ``derived`` kernel sets (a recipe's sources
    generated) and ``compiled`` modules (compiler runs that published a module)."""
    with _loaded_lock:
        return dict(_counts)


def _count(kind: str) -> None:
    with _loaded_lock:
        _counts[kind] += 1


def build(sources, *, cache_dir=None, flags=None, jobs=None, progress: ProgressFn | None = None,
          runtime_dir=None) -> Module:
    """Compile (or fetch from the cache) and load the kernel library of ``sources``.

    Args:
        sources: a GeneratedSources (anything with ``files``: (file name, text) pairs).
        cache_dir: the cache root; default ``FLAREGEN_CACHE`` or the user cache directory.
        flags: None (defaults), a string of extra flags, or a list replacing the defaults;
            ``FLAREGEN_CXXFLAGS`` is appended either way.
        jobs: parallel compilations (default: the number of CPUs).
        progress: ``progress(done, total, label)``, called as units finish and after linking.
        runtime_dir: the kernel ABI headers (default: the installed ones).

    Raises CompilerNotFoundError, CompilationError, CacheError (unusable cache folder, lock
    not obtained in time), CoreError (the prebuilt core missing or stale, or ``runtime_dir``
    headers that are not the core's), or InputError/OptionError for bad input.
    """
    start = time.perf_counter()
    core()  # a missing or stale core is said before any work
    files = _files_of(sources)
    jobs = _jobs(jobs)
    runtime = Path(runtime_dir) if runtime_dir is not None else default_runtime_dir()
    compiler = find_compiler()
    cache = Cache(cache_dir)
    choice = requested_flags(flags)

    plan = plan_build(files, compiler, choice.flags, runtime)
    found = _lookup(plan.key, cache)
    if found is None and choice.portable:
        # Probe only on a miss: a published module proves its flags were accepted.
        fallback = portable_flags(compiler, choice.flags)
        if fallback != choice.flags:
            plan = plan_build(files, compiler, fallback, runtime)
            found = _lookup(plan.key, cache)
    from_cache = True
    if found is not None:
        try:
            return _import(plan.key, found, from_cache, start, cache)
        except AbiRefused as exc:  # stamped for another ABI: set aside, rebuilt below
            cache.unpublish(plan.key, found, reason=str(exc))
    with cache.lock(plan.key):
        found = cache.published(plan.key, heal=True)
        if found is None:
            from_cache = False
            found = _build_module(plan, compiler, cache, jobs, progress)
            _count("compiled")
    try:
        return _import(plan.key, found, from_cache, start, cache)
    except AbiRefused as exc:
        raise CoreError(f"{exc}; the kernel headers in {runtime} are not those the core was "
                        "built with (build with the installed runtime folder)") from None


def build_recipe(recipe: dict, make_sources, *, cache_dir=None, progress=None,
                 stage=None, pipelined: bool = False) -> Module:
    """The module of a *recipe*: a JSON-able description of what ``make_sources()`` generates.

    A warm cache maps the recipe (with the compiler, flags, kernel ABI headers and the text of
    flaregen's own code and templates) straight to its published module, so a repeated render
    skips deriving, pruning and printing hundreds of kernels; otherwise ``make_sources()`` is
    called, built as usual and the mapping recorded.

    With ``pipelined``, ``make_sources(pipeline)`` is given a :class:`.pipeline.Pipeline`
    that is already compiling the ABI stamp, and to which it hands each path's kernels as
    they are derived (``pipeline.kernels_ready``), so their units compile meanwhile;
    ``stage(name, detail)`` hears of every step (derive, refit, generate, compile, link).
    """
    core()
    compiler = find_compiler()
    choice = requested_flags(None)
    runtime = default_runtime_dir()
    digest = _recipe_hash(recipe, compiler, choice.flags, runtime)
    cache = Cache(cache_dir)
    key = cache.recipe_module(digest)
    if key is not None:
        found = _lookup(key, cache)
        if found is not None:
            try:
                return _import(key, found, True, time.perf_counter(), cache)
            except AbiRefused as exc:  # set aside; the build below makes a new one
                cache.unpublish(key, found, reason=str(exc))
    if not pipelined:
        sources = make_sources()
        _count("derived")
        module = build(sources, cache_dir=cache_dir, progress=progress)
    else:
        from .pipeline import Pipeline

        with Pipeline(cache_dir, _jobs(None), stage) as pipe:
            sources = make_sources(pipe)
            _count("derived")
            module = build(sources, cache_dir=cache_dir, progress=_staged(progress, stage))
    cache.record_recipe(digest, module.key)
    return module


def load_published(key: str, *, cache_dir=None) -> Module:
    """The published module ``key`` of the cache (its library checked against the
    manifest's sha256), loaded; CacheError if the cache holds no valid one or the core
    refuses its ABI stamp. Builds nothing and needs no compiler."""
    cache = Cache(cache_dir)
    found = _lookup(key, cache)
    if found is None:
        raise CacheError(f"the build cache {cache.root} holds no valid module {key[:16]}")
    try:
        return _import(key, found, True, time.perf_counter(), cache)
    except AbiRefused as exc:
        raise CacheError(f"{exc}; build it again with this flaregen") from None


def no_kernels() -> Module:
    """A module without kernels, served by the core alone: for renders whose every job runs
    the exact tracer (nothing is derived or compiled)."""
    return Module(empty_library(), None, "", True, 0.0, ())


def _staged(progress, stage):
    """The final build's progress callback, also telling ``stage`` of the link."""
    if stage is None:
        return progress

    def report(done: int, total: int, label: str) -> None:
        stage("linked" if label == "link" else "final", label)
        if done == total - 1:  # every unit is there: the link runs next
            stage("link", "")
        if progress is not None:
            progress(done, total, label)
    return report


def _recipe_hash(recipe: dict, compiler: Compiler, flags, runtime: Path) -> str:
    import hashlib
    import json

    from ..resources import templates_dir

    h = hashlib.sha256(json.dumps(recipe, sort_keys=True, default=str).encode())
    h.update(compiler.version.encode())
    h.update(" ".join(flags).encode())
    h.update(json.dumps(abi_stamp(runtime)).encode())
    package = Path(__file__).resolve().parent.parent
    for folder, pattern in ((package, "*.py"), (templates_dir(), "*.j2"),
                            (runtime, KERNEL_HEADERS + "*.h")):
        for path in sorted(folder.rglob(pattern)):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def compile_seconds(sources, *, cache_dir=None, flags=None, runtime_dir=None) -> dict:
    """Per translation unit of ``sources`` (file name), the recorded wall time of compiling
    it into the cache, or None where it was never compiled there (no compiler run)."""
    runtime = Path(runtime_dir) if runtime_dir is not None else default_runtime_dir()
    compiler = find_compiler()
    flag_list = portable_flags(compiler, requested_flags(flags).flags)
    plan = plan_build(_files_of(sources), compiler, flag_list, runtime)
    cache = Cache(cache_dir)
    return {u.name: cache.object_seconds(u.key) for u in plan.units if not u.runtime}


def _lookup(key: str, cache: Cache) -> Module | Path | None:
    with _loaded_lock:
        module = _loaded.get(key)
    return module if module is not None else cache.published(key)


def _build_module(plan: BuildPlan, compiler: Compiler, cache: Cache, jobs: int,
                  progress: ProgressFn | None) -> Path:
    cache.sweep()
    total = len(plan.units) + 1
    objects = compile_units(plan, compiler, cache, jobs, progress, total)
    so_name = LIBRARY_NAME
    with cache.staging(f"module-{plan.key[:16]}") as stage:
        link_cmd = link_shared(compiler, objects, stage / so_name, plan.link_flags,
                               cache.log_path("link", plan.key))
        manifest = {
            "files": [u.name for u in plan.units if not u.runtime],
            "objects": {("runtime/" if u.runtime else "") + u.name: u.key for u in plan.units},
            "flags": list(plan.flags), "link_command": link_cmd,
            "compiler": list(compiler.argv), "compiler_version": compiler.version,
            "flaregen": __version__, "abi": list(plan.abi),
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        published = cache.publish(stage, plan.key, so_name, manifest)
    if progress is not None:
        progress(total, total, "link")
    return published


def _import(key: str, found: Module | Path, from_cache: bool, start: float,
            cache: Cache) -> Module:
    """The Module of ``key``: its library opened from ``found`` the first time in this
    process, then the same library again (with this call's ``from_cache`` and timing);
    AbiRefused when the core refuses the library's ABI stamp."""
    with _loaded_lock:
        module = _loaded.get(key)
        if module is not None:
            return replace(module, from_cache=True, build_seconds=time.perf_counter() - start)
        try:
            native = load_library(found)
        except ImportError as exc:
            raise _import_failure(key, found, exc, cache) from exc
        module = Module.wrap(native, found, key, from_cache, time.perf_counter() - start)
        _loaded[key] = module
        return module


def _import_failure(key: str, so: Path, exc: ImportError, cache: Cache) -> CompilationError:
    """Unpublish a library that links but does not load (e.g. a function declared in one
    unit and defined in none: shared libraries may keep undefined symbols) and explain."""
    manifest = cache.manifest(key) or {}
    cmd = manifest.get("link_command") or [str(so)]
    log = cache.log_path("import", key)
    log.write_text(f"loading {so}\nlink command: {' '.join(cmd)}\n\n{exc}\n")
    cache.unpublish(key, so)
    return CompilationError(f"the linked kernel library does not load: {exc}\n"
                            "  (is a function declared in one unit but defined in none?)",
                            cmd, str(log))


def _files_of(sources) -> tuple[tuple[str, str], ...]:
    files = getattr(sources, "files", None)
    if files is None:
        raise InputError(f"build() takes GeneratedSources (with .files); "
                         f"got {type(sources).__name__}")
    try:
        return tuple((name, text) for name, text in files)
    except (TypeError, ValueError):
        raise InputError("GeneratedSources.files must be (file name, text) pairs") from None


def _jobs(jobs) -> int:
    if jobs is None:
        return os.cpu_count() or 1
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise OptionError(f"jobs must be a positive integer; got {jobs!r}")
    return jobs
