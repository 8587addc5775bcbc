"""Timing helpers shared by the benchmarks: medians, wall time per ray, benchmark inputs.

Takes callables and systems; returns nanoseconds per ray (the median of repeats after a
warm-up call) and the rays a system is timed on (domain rays of its lens, else uniform).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..domain import sample_domain
from ..poly.system import PolySystem

__all__ = ["bench_inputs", "median", "wall_ns"]


def median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def wall_ns(fn: Callable[[], object], n: int, repeats: int, pick=median) -> float:
    """Wall time per ray of ``fn()`` over ``n`` rays (``pick`` of the repeats, median by
    default), after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e9 / n)
    return float(pick(times))


def bench_inputs(system: PolySystem, lens, n: int) -> np.ndarray:
    """``n`` rays to time ``system`` on: its lens's domain rays (seeded), else uniform in
    [-1, 1] per input."""
    rng = np.random.default_rng(11)
    if lens is not None and system.inputs[:4] == ("x", "y", "dx", "dy"):
        x = sample_domain(lens, n, rng, spectral="lambda" in system.inputs)
        return x[:, :system.n_inputs]
    return rng.uniform(-1.0, 1.0, (n, system.n_inputs))
