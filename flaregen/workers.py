"""Worker processes for the builds' CPU-bound fits (refits, per-light and piecewise fits).

:func:`process_pool` starts a pool of ``forkserver`` processes (``spawn`` where there is no
forkserver), so that no lock or file descriptor of the caller is inherited; workers start
inside :func:`main_hidden`, which keeps them from re-running the caller's ``__main__`` and
gives each one BLAS thread. :func:`ordered_map` runs a function over items in such a pool and
yields the results in order; if the pool cannot start or breaks, it warns and runs the rest
in this process, so results never depend on the pool. The number of workers is
:func:`worker_count`: an explicit number, else ``FLAREGEN_REFIT_WORKERS``, else 2 (or the
cores there are).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator

from .errors import CacheWarning, OptionError

__all__ = ["WORKERS_ENV", "main_hidden", "ordered_map", "process_pool", "stop_pool",
           "worker_count"]

WORKERS_ENV = "FLAREGEN_REFIT_WORKERS"
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
POOL_ERRORS = (cf.BrokenExecutor, RuntimeError, OSError)


def worker_count(workers: int | None = None) -> int:
    """``workers``, or ``FLAREGEN_REFIT_WORKERS``, or min(2, cores); checked."""
    if workers is None:
        env = os.environ.get(WORKERS_ENV, "").strip()
        workers = int(env) if env.isdigit() else min(2, os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise OptionError(f"workers must be a positive integer; got {workers!r}")
    return workers


@contextlib.contextmanager
def main_hidden():
    """Hide the main module's file and spec while worker processes start: they need only
    flaregen (jobs are pickled by reference), and a script without a ``__main__`` guard
    must not run again in them. Workers get one BLAS thread each."""
    main = sys.modules.get("__main__")
    saved = {name: main.__dict__[name] for name in ("__file__", "__spec__")
             if main is not None and name in main.__dict__}
    env = {name: os.environ.get(name) for name in _ONE_THREAD}
    os.environ.update(dict.fromkeys(_ONE_THREAD, "1"))
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            main.__dict__["__spec__"] = None
        yield
    finally:
        if main is not None:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)
        for name, value in env.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _ignore_interrupts() -> None:
    """Workers leave Ctrl-C (which the terminal sends the whole process group) to the
    caller, which stops them (:func:`stop_pool`) and reports it once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def process_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A pool of ``workers`` forkserver (else spawn) processes that ignore SIGINT; submit
    inside :func:`main_hidden`."""
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    return cf.ProcessPoolExecutor(workers, mp_context=context, initializer=_ignore_interrupts)


def stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the workers now (an interrupted build must not
    wait for their fits; Python 3.11's executor has no public way to end its workers)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(OSError, AttributeError, ValueError):
            process.terminate()


def _pool_failed(what: str, exc: BaseException) -> None:
    warnings.warn(f"{what} worker processes unavailable ({type(exc).__name__}: {exc}); "
                  "working in this process", CacheWarning, stacklevel=4)


def ordered_map(fn: Callable, items: Iterable, workers: int | None = None,
                what: str = "fit") -> Iterator:
    """``fn(item)`` for every item, in order, computed in worker processes (``fn`` and the
    items are pickled; ``fn`` must be a module-level function). An exception of ``fn`` is
    raised from the iteration at its item; a pool that cannot start or breaks leaves the
    remaining items to this process."""
    items = list(items)
    count = worker_count(workers)
    if count == 1 or len(items) < 2:
        yield from map(fn, items)
        return
    futures: list[cf.Future | None] = []
    pool = None
    try:
        try:
            pool = process_pool(min(count, len(items)))
            with main_hidden():
                futures = [pool.submit(fn, item) for item in items]
        except (*POOL_ERRORS, ValueError, ImportError) as exc:
            _pool_failed(what, exc)
        for i, item in enumerate(items):
            future = futures[i] if i < len(futures) else None
            if future is None:
                yield fn(item)
                continue
            try:
                result = future.result()
            except cf.process.BrokenProcessPool as exc:
                _pool_failed(what, exc)
                futures = futures[:i]  # this item and the rest run here
                result = fn(item)
            yield result
    except BaseException:  # an interrupt, or the caller's error: stop the workers at once
        if pool is not None:
            stop_pool(pool)
            pool = None
        raise
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
