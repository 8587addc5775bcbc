"""Timing helpers shared by the benchmarks: medians and benchmark inputs.

Takes systems; returns the rays a system is timed on (domain rays of its lens, else
uniform). Timed runs side by side: :mod:`flaregen.rounds`.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence

import numpy as np

from ..domain import sample_domain
from ..poly.system import PolySystem

__all__ = ["bench_inputs", "median"]


def median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def bench_inputs(system: PolySystem, lens, n: int) -> np.ndarray:
    """``n`` rays to time ``system`` on: its lens's domain rays (seeded), else uniform in
    [-1, 1] per input."""
    rng = np.random.default_rng(11)
    if lens is not None and system.inputs[:4] == ("x", "y", "dx", "dy"):
        x = sample_domain(lens, n, rng, spectral="lambda" in system.inputs)
        return x[:, :system.n_inputs]
    return rng.uniform(-1.0, 1.0, (n, system.n_inputs))
