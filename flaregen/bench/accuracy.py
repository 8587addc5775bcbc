"""Reproducible accuracy tables: pruning methods at comparable term counts, Taylor vs refit.

Takes a lens, paths and degrees; returns rows (dictionaries) that ``flaregen report`` prints
as markdown (the documentation's accuracy tables).

- :func:`pruning_rows`: for each path and degree, ``coefficient``, ``bound`` and ``budget``
  pruning each tuned (by bisection of its threshold) to keep about the same number of terms,
  with the max sensor error of the pruned Taylor system and of its refit.
- :func:`refit_rows`: the Taylor polynomial's max error against the refitted system's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from ..accuracy import measure_accuracy
from ..lens.model import Lens
from ..passes import prune, refit
from ..path import path_label
from ..poly.system import PolySystem
from ..poly.transfer import ghost_system

__all__ = ["prune_to_terms", "pruning_rows", "refit_rows"]


def prune_to_terms(system: PolySystem, method: str, target: int, lens: Lens) -> PolySystem:
    """The ``method`` pruning whose level keeps the term count closest to ``target``
    (bisection of the threshold on a log scale)."""
    def at(level: float) -> PolySystem:
        if method == "budget":
            return prune(system, "budget", budget_um=level, lens=lens)
        return prune(system, method, threshold=level, lens=lens)

    lo, hi = -16.0, 8.0  # log10 of the level
    best = system
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        candidate = at(10.0**mid)
        if abs(candidate.terms - target) < abs(best.terms - target):
            best = candidate
        if candidate.terms > target:
            lo = mid
        else:
            hi = mid
    return best


def pruning_rows(lens: Lens, paths: Sequence, degrees: Sequence[int], keep: float = 0.6,
                 samples: int = 5000, progress: Callable[[str], None] | None = None) -> list:
    """Terms kept and max error (px) of each pruning method at about ``keep`` of the terms."""
    rows = []
    for ghost in paths:
        for degree in degrees:
            if progress:
                progress(f"{path_label(ghost)} degree {degree}")
            base = ghost_system(lens, ghost, degree)
            target = max(1, round(keep * base.terms))
            variants = [("none", base)] + [(m, prune_to_terms(base, m, target, lens))
                                           for m in ("coefficient", "bound", "budget")]
            for method, system in variants:
                rows.append({
                    "path": path_label(ghost), "degree": degree, "method": method,
                    "level": system.info.passes[-1] if system.info.passes else "-",
                    "terms": system.terms,
                    "max_px": measure_accuracy(system, samples=samples).max_px,
                    "refit_max_px": measure_accuracy(refit(system), samples=samples).max_px})
    return rows


def refit_rows(lens: Lens, paths: Sequence, degrees: Sequence[int], samples: int = 5000,
               progress: Callable[[str], None] | None = None) -> list:
    """Taylor against refit max error (px) per path and degree."""
    rows = []
    for ghost in paths:
        row = {"path": path_label(ghost)}
        for degree in degrees:
            if progress:
                progress(f"{path_label(ghost)} degree {degree}")
            system = ghost_system(lens, ghost, degree)
            taylor = measure_accuracy(system, samples=samples).max_px
            fitted = measure_accuracy(refit(system), samples=samples).max_px
            row[f"taylor{degree}"] = taylor
            row[f"refit{degree}"] = fitted
            row[f"gain{degree}"] = taylor / fitted if fitted > 0 else math.inf
        rows.append(row)
    return rows
