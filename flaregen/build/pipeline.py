"""Compile while deriving: a cold build's compilations start before its sources are done.

:class:`Pipeline` takes the cache, compiler and flags of a build; on entry it starts
compiling the kernel library's ABI stamp (it depends on no lens) in a background thread, and
:meth:`Pipeline.kernels_ready` takes a path's finished kernels as soon as they exist and
starts compiling the unit of every structure not seen before, while the caller goes on
deriving the next paths. Each unit is compiled into the object cache under the key the final
build computes (:func:`~flaregen.build.signature.plan_build` of the same text), so the final
:func:`~flaregen.build.build` finds these objects cached (or waits on their locks while they
finish) and compiles only the registry. A compilation that fails here is left for the final
build, which compiles it again and reports the error with the compiler's log.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import threading
from collections.abc import Callable

from ..errors import FlaregenError
from ..resources import runtime_dir as default_runtime_dir
from .cache import Cache
from .compiler import Processes, find_compiler, portable_flags, requested_flags
from .objects import _compile_one
from .signature import Unit, plan_build

__all__ = ["Pipeline", "StageFn"]

StageFn = Callable[[str, str], None]


class Pipeline:
    """``with Pipeline(cache_dir, jobs, stage) as pipe: ... pipe.kernels_ready(systems,
    form, dtype) ...``; ``stage(name, detail)`` is told when each compilation starts
    (``compile``) and is passed on to the caller's steps (``pipe.stage``)."""

    def __init__(self, cache_dir=None, jobs: int = 2, stage: StageFn | None = None):
        self.cache = Cache(cache_dir)
        self.compiler = find_compiler()
        choice = requested_flags(None)
        self.flags = (portable_flags(self.compiler, choice.flags) if choice.portable
                      else choice.flags)
        self.runtime = default_runtime_dir()
        self._stage = stage
        self._pool = cf.ThreadPoolExecutor(max_workers=max(1, jobs),
                                           thread_name_prefix="flaregen-compile")
        self._processes = Processes()
        self._seen: set[str] = set()
        self._lock = threading.Lock()
        self.started: list[str] = []

    def __enter__(self) -> Pipeline:
        stamp = plan_build((("pipeline_probe.cpp", ""),), self.compiler, self.flags,
                           self.runtime).units[0]  # the runtime's unit: the ABI stamp
        self._submit(stamp)
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None:
            self._processes.kill_all()
        self._pool.shutdown(wait=True, cancel_futures=exc_type is not None)

    def stage(self, name: str, detail: str = "") -> None:
        """Report a step of the caller (``derive``, ``refit``, ``generate``)."""
        if self._stage is not None:
            self._stage(name, detail)

    def kernels_ready(self, systems: dict, form: str, dtype: str) -> None:
        """Start compiling the units of ``systems`` ({kernel name: PolySystem}) whose
        structure has not been seen yet (for ``auto``, the units of every candidate form)."""
        from ..codegen.emit import generate, unit_of
        from .autoform import AUTO, candidate_forms

        for name, system in systems.items():
            units = (candidate_forms(system, dtype) if form == AUTO
                     else {form: unit_of(system, form, dtype)})
            for one, unit in units.items():
                with self._lock:
                    if unit in self._seen:
                        continue
                    self._seen.add(unit)
                text = generate({name: system}, form=one, dtype=dtype).text(f"{unit}.cpp")
                self._submit(plan_build(((f"{unit}.cpp", text),), self.compiler, self.flags,
                                        self.runtime).units[1])

    def _submit(self, unit: Unit) -> None:
        if self.cache.object_ok(unit.key):
            return
        self.started.append(unit.name)
        self._pool.submit(self._compile, unit)

    def _compile(self, unit: Unit) -> None:
        self.stage("compile", unit.name)
        # a failure is left to the final build, which compiles it again and reports it
        with contextlib.suppress(FlaregenError):
            _compile_one(unit, self.compiler, self.flags, self.cache, self._processes)
        self.stage("compiled", unit.name)
