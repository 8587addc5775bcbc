"""``flaregen accuracy --piecewise | --per-light TX,TY``: adaptive piecewise fits per path.

Per path and degree: the pieces the splitter needed for ``--target-px``, terms per piece (what
one ray evaluates), the inputs it split, fit seconds, and the max and p99.9 error on the fixed
held-out rays (:func:`flaregen.fitting.fitdata.heldout`: 100 000 clipped landing rays over the whole
domain, or over the pupil at the light's direction), measured against the exact tracer.
``--map`` adds where the error of the fit sits (:func:`flaregen.fitting.errormap.error_map`).
"""

from __future__ import annotations

import argparse
import math

from ..fitting.errormap import error_map, error_stats, sensor_errors_px
from ..fitting.fitdata import heldout, light_direction
from ..fitting.piecewise import fit_piecewise
from ..options import parse_float_list
from ..path import path_label
from ..progress import Progress
from ..settings import OPTIONS, add_options

__all__ = ["add_arguments", "run_piecewise"]


def angles_option(text: str) -> tuple[float, float]:
    values = parse_float_list(text, "--per-light", count=2)
    if not all(math.isfinite(v) and abs(v) < 90.0 for v in values):
        raise argparse.ArgumentTypeError(f"--per-light: field angles must be finite and within "
                                         f"(-90, 90) deg, got {text!r}")
    return values[0], values[1]


def target_option(text: str) -> float:
    """The ``--target-px`` argparse type: the option table's (flaregen.settings)."""
    return OPTIONS["target_px"].cli_type()(text)


def add_arguments(p) -> None:
    """The piecewise options of ``flaregen accuracy``."""
    g = p.add_argument_group("piecewise and per-light fits")
    g.add_argument("--piecewise", action="store_true",
                   help="adaptive pieces over positions and directions")
    g.add_argument("--per-light", type=angles_option, metavar="TX,TY",
                   help="fit the pupil only, for a point light at these field angles (deg)")
    g.add_argument("--target-px", type=target_option, default=0.1, metavar="X",
                   help="split pieces until each is within X sensor pixels (default 0.1)")
    add_options(g, ("max_pieces",), defaults=True)
    g.add_argument("--map", action="store_true", help="show where each fit's error sits")


def run_piecewise(args, lens, paths) -> int:
    """Fit and measure every path at every degree; print one row per fit."""
    rows, maps = [], []
    direction = None if args.per_light is None else light_direction(lens, args.per_light)
    with Progress(len(paths) * len(args.degree), "fit", enabled=not args.quiet) as bar:
        for path in paths:
            data = heldout(lens, path, args.wavelength, args.per_light)
            for degree in args.degree:
                system, log = fit_piecewise(lens, path, args.wavelength, degree,
                                            args.target_px, direction=direction,
                                            max_pieces=args.max_pieces, seed=args.seed)
                err = sensor_errors_px(system, data, lens)
                rows.append((path, degree, system, log, error_stats(err)))
                if args.map:
                    maps.append((path, degree, error_map(lens, path, data, err)))
                bar.advance()
    where = ("the whole domain" if direction is None
             else f"the pupil, light at {args.per_light[0]:g},{args.per_light[1]:g} deg")
    print(f"{lens.name}: {'per-light' if direction is not None else 'piecewise'} fits at "
          f"{args.wavelength:g} nm, target {args.target_px:g} px; errors on the fixed held-out "
          f"landing rays over {where}")
    print(f"{'path':>10} {'deg':>3} {'pieces':>6} {'terms':>6} {'split':>12} {'fit s':>6} "
          f"{'rays':>7} {'max px':>9} {'p99.9 px':>9} {'rms px':>9}")
    for path, degree, system, log, stats in rows:
        split = ",".join(system.split_inputs) or "-"
        print(f"{path_label(path):>10} {degree:3d} {system.n_pieces:6d} "
              f"{system.terms_per_piece:6d} {split:>12} {log.seconds:6.1f} {stats.rays:7d} "
              f"{stats.max_px:9.4f} {stats.p999_px:9.4f} {stats.rms_px:9.4f}")
    for path, degree, emap in maps:
        print(f"\n{path_label(path)} degree {degree}:")
        print("\n".join(emap.lines()))
    return 0
