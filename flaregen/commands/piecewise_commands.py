"""``flaregen accuracy --piecewise | --fit-light TX,TY``: adaptive piecewise fits per path.

Per path and degree: the pieces the splitter needed for ``--target-px``, terms per piece (what
one ray evaluates), the inputs it split, fit seconds, and the max and p99.9 error on the fixed
held-out rays (:func:`flaregen.fitting.fitdata.heldout`: 100 000 clipped landing rays over the whole
domain, or over the pupil at the light's direction), measured against the exact tracer.
``--map`` adds where the error of the fit sits (:func:`flaregen.fitting.errormap.error_map`).
"""

from __future__ import annotations

from ..fitting.errormap import error_map, error_stats, sensor_errors_px
from ..fitting.fitdata import heldout, light_direction
from ..fitting.piecewise import fit_piecewise
from ..path import path_label
from ..progress import Progress
from ..settings import add_options

__all__ = ["add_arguments", "run_piecewise"]


def add_arguments(p) -> None:
    """The piecewise options of ``flaregen accuracy``."""
    g = p.add_argument_group("piecewise and per-light fits")
    add_options(g, ("pieces", "fit_light"))
    add_options(g, ("target_px", "max_pieces"), defaults=True)
    add_options(g, ("error_map",))


def run_piecewise(args, lens, paths) -> int:
    """Fit and measure every path at every degree; print one row per fit."""
    rows, maps = [], []
    direction = None if args.fit_light is None else light_direction(lens, args.fit_light)
    with Progress(len(paths) * len(args.degree), "fit", enabled=not args.quiet) as bar:
        for path in paths:
            data = heldout(lens, path, args.wavelength, args.fit_light)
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
             else f"the pupil, light at {args.fit_light[0]:g},{args.fit_light[1]:g} deg")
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
