"""Interleaved timing: every candidate once per round, in a shuffled order, round after round.

Takes candidates ``{key: fn}``, each ``fn()`` timing one run and returning its ns per ray, and
a number of rounds; returns ``{key: Spread}``: the median and quartiles of each candidate's
runs. On a shared machine others' work comes and goes over seconds; timing one candidate's
repeats back to back lets that drift into the ratios between candidates, whereas rounds of
all of them (A/B/A/B, the order shuffled per round so that no candidate always follows the
same one) spread it over every candidate alike.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Spread", "interleaved", "wall_run"]


@dataclass(frozen=True)
class Spread:
    """ns per ray of one candidate: the median of its runs, their quartiles and count."""

    median: float
    q1: float
    q3: float
    runs: int


def wall_run(fn: Callable[[], object], n: int) -> Callable[[], float]:
    """A candidate timing ``fn()`` over ``n`` rays by the wall clock, after one untimed call
    (as the native timers warm up before their timed run)."""
    def run() -> float:
        fn()
        start = time.perf_counter()
        fn()
        return (time.perf_counter() - start) * 1e9 / n
    return run


def interleaved(candidates: Mapping[Hashable, Callable[[], float]], rounds: int,
                seed: int = 0) -> dict:
    """``rounds`` rounds of one run of every candidate in a shuffled order (seeded)."""
    rng = random.Random(seed)
    keys = list(candidates)
    runs: dict = {key: [] for key in keys}
    for _ in range(rounds):
        rng.shuffle(keys)
        for key in keys:
            runs[key].append(float(candidates[key]()))
    out = {}
    for key, values in runs.items():
        q1, median, q3 = np.percentile(values, [25, 50, 75])
        out[key] = Spread(float(median), float(q1), float(q3), len(values))
    return out
