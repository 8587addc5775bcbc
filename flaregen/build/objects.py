"""Compile a plan's translation units into the object cache, in parallel.

Takes a :class:`~flaregen.build.signature.BuildPlan`, the compiler, the cache, a job count
and an optional progress callback; returns the object file of every unit (in plan order).
Units already in ``objects/`` are not compiled. Each compilation holds the lock of its object
key and re-checks, so processes sharing a cache compile a unit once. A cached object that
does not match its recorded sha256 is quarantined (with a warning, from the calling thread)
and compiled again. If the build fails or is interrupted, the compilers still running are killed.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import time
import warnings
from collections.abc import Callable
from pathlib import Path

from ..errors import CacheWarning
from .cache import Cache
from .compiler import Compiler, Processes, compile_object
from .signature import BuildPlan, Unit

__all__ = ["ProgressFn", "compile_units"]

ProgressFn = Callable[[int, int, str], None]


def compile_units(plan: BuildPlan, compiler: Compiler, cache: Cache, jobs: int,
                  progress: ProgressFn | None = None, total: int | None = None) -> list[Path]:
    """Object files of ``plan.units``; ``progress(done, total, label)`` is called from the
    calling thread as each unit is found cached or finishes compiling (``total`` defaults to
    the number of units; the caller may count further steps)."""
    total = total or len(plan.units)
    done = 0

    def report(label: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total, label)

    todo: dict[str, Unit] = {}
    for unit in plan.units:
        if cache.object_ok(unit.key):
            report(f"{unit.name} (cached)")
        elif unit.key in todo:
            report(f"{unit.name} (same text as {todo[unit.key].name})")
        else:
            todo[unit.key] = unit
    if todo:
        _compile_all(list(todo.values()), compiler, plan.flags, cache, jobs, report)
    return list(dict.fromkeys(cache.object_path(unit.key) for unit in plan.units))


def _compile_all(units: list[Unit], compiler: Compiler, flags: tuple[str, ...], cache: Cache,
                 jobs: int, report: Callable[[str], None]) -> None:
    processes = Processes()
    with cf.ThreadPoolExecutor(max_workers=max(1, min(jobs, len(units)))) as pool:
        futures = {pool.submit(_compile_one, u, compiler, flags, cache, processes): u
                   for u in units}
        try:
            for future in cf.as_completed(futures):
                note = future.result()
                if note is not None:
                    warnings.warn(note, CacheWarning, stacklevel=4)
                report(futures[future].name)
        except BaseException:
            for future in futures:
                future.cancel()
            processes.kill_all()
            raise


def _compile_one(unit: Unit, compiler: Compiler, flags: tuple[str, ...], cache: Cache,
                 processes: Processes) -> str | None:
    """Compile ``unit`` into the cache unless a good object is there by the time its lock is
    held; returns the warning about a damaged object that was set aside, if any."""
    with cache.lock(unit.key):
        if cache.object_ok(unit.key):
            return None
        note = cache.heal_object(unit.key)
        folder = cache.write_source(unit.key, [*unit.side_files, (unit.name, unit.text)])
        source = folder / unit.name
        tmp = cache.new_object_path(unit.key)
        try:
            start = time.perf_counter()
            compile_object(compiler, source, tmp, flags, unit.includes,
                           cache.log_path(unit.name, unit.key), unit.name, processes)
            cache.store_object(tmp, unit.key, time.perf_counter() - start)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
    return note
