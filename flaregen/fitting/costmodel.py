"""Cost model: per path, the cheapest kernel kind that meets a target error.

Takes a lens, a path, a point light and a target in sensor pixels; builds the candidates
{Taylor at degree d, least-squares refit at degree d (both over the whole domain), per-light
single polynomial at degree d, per-light pieces at degree d}, measures each on the same fixed
held-out rays (100 000 clipped landing rays at the light's direction, exact tracer), and
returns them as :class:`Candidate` rows with :func:`cheapest` picking the one with the fewest
floating-point operations per ray among those within the target (build seconds break ties).
Operations per ray are the Horner lowering's count (:meth:`flaregen.codegen.ir.Cost.flops`,
an FMA counted as two) plus, for pieces, the piece selection
(:attr:`~flaregen.poly.piecewise.PiecewiseSystem.select_ops`) and the run overhead of a
piecewise unit (:data:`PIECE_RUN_FLOPS`: the lookup pass, and the grouping by piece of the
rays that do not come in blocks of one piece, on rays in a pupil grid's scan order, in
operation equivalents; measured, see docs/src/CHANGELOG.md).
Every candidate has the same outputs (x, y, dx, dy), so the counts compare.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..codegen import lower
from ..lens.model import Lens
from ..passes.refit import refit
from ..poly.transfer import ghost_system
from .errormap import error_stats, sensor_errors_px
from .fitdata import heldout, light_direction
from .piecewise import fit_piecewise

__all__ = ["PIECE_RUN_FLOPS", "Candidate", "candidates", "cheapest", "flops_per_ray"]

# What a piecewise unit costs beyond one of its pieces alone, on rays in scan order, in
# operations of that piece: (ns of the unit - ns of the piece) / ns of the piece x the
# piece's operations (flaregen.bench.piecewise --hard, (9, 7) and (10, 8) at 6,3 deg, d5 and d7
# pieces, one run on a 2-core AVX2 machine): 111-135 (114 and 111 on (9, 7)). In random
# order 240-320. The former unit (runs of one piece, scalar tails) measured 171-211 in scan
# order in the same session there, and 600 on the machine of the first per-light path
# table (2026-12-15).
PIECE_RUN_FLOPS = 120


@dataclass(frozen=True)
class Candidate:
    """One way to evaluate a path: its kind, degree, pieces, terms per ray (all outputs), FP
    operations per ray, build seconds and held-out error; ``system`` what it evaluates."""

    kind: str
    degree: int
    pieces: int
    terms: int
    flops: int
    build_s: float
    max_px: float
    p999_px: float
    system: object = None

    def meets(self, target_px: float) -> bool:
        return self.max_px <= target_px


def flops_per_ray(system) -> int:
    """FP operations per ray of a PolySystem or PiecewiseSystem (Horner form)."""
    pieces = getattr(system, "pieces", None)
    if pieces is None:
        return lower(system, "horner").cost.flops
    return (max(lower(p, "horner").cost.flops for p in pieces) + system.select_ops
            + PIECE_RUN_FLOPS)


def _candidate(kind, system, degree, seconds, data, lens) -> Candidate:
    stats = error_stats(sensor_errors_px(system, data, lens))
    pieces = getattr(system, "n_pieces", 1)
    terms = getattr(system, "terms_per_piece", None) or system.terms
    return Candidate(kind, degree, pieces, terms, flops_per_ray(system), seconds,
                     stats.max_px, stats.p999_px, system)


def candidates(lens: Lens, path, light_deg, target_px: float = 0.1,
               general_degrees=(5, 7), light_degrees=(5, 7, 9, 11, 13, 15),
               piece_degrees=(5, 7, 9), refit_samples: int = 20_000) -> list[Candidate]:
    """Every candidate of ``path`` for a light at ``light_deg`` (theta_x, theta_y degrees).

    Per-light single polynomials stop at the first degree that meets the target."""
    data = heldout(lens, path, 550.0, light_deg)
    d = light_direction(lens, light_deg)
    out = []
    for degree in general_degrees:
        t0 = time.perf_counter()
        taylor = ghost_system(lens, path, degree, 550.0)
        t1 = time.perf_counter()
        out.append(_candidate("taylor", taylor, degree, t1 - t0, data, lens))
        fitted = refit(taylor, lens, samples=max(refit_samples, 12 * taylor.terms))
        out.append(_candidate("refit", fitted, degree, time.perf_counter() - t0, data, lens))
    for degree in light_degrees:
        system, log = fit_piecewise(lens, path, 550.0, degree, target_px, direction=d,
                                    max_pieces=1)
        out.append(_candidate("per-light", system.pieces[0], degree, log.seconds, data, lens))
        if out[-1].meets(target_px):
            break
    for degree in piece_degrees:
        system, log = fit_piecewise(lens, path, 550.0, degree, target_px, direction=d)
        out.append(_candidate("per-light pieces", system, degree, log.seconds, data, lens))
    return out


def cheapest(found: list[Candidate], target_px: float) -> Candidate | None:
    """The candidate with the fewest FP operations per ray within ``target_px`` (None if no
    candidate meets it)."""
    ok = [c for c in found if c.meets(target_px)]
    return min(ok, key=lambda c: (c.flops, c.build_s), default=None)
