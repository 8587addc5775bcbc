"""``flaregen report pruning|refit LENS``: the README's accuracy tables, as markdown."""

from __future__ import annotations

import sys

from ..lens import load_lens
from ..options import parse_ghost_selection, parse_int_list, positive_int, unit_fraction
from ..poly.transfer import MAX_DEGREE
from ..reports import pruning_rows, refit_rows

__all__ = ["register"]


def _say(args):
    return None if args.quiet else (lambda text: print(f"report: {text}", file=sys.stderr))


def _report(args) -> int:
    lens = load_lens(args.lens)
    paths = parse_ghost_selection(args.ghosts, lens)
    if args.table == "pruning":
        rows = pruning_rows(lens, paths, args.degree, keep=args.keep, samples=args.samples,
                            progress=_say(args))
        print(f"{lens.name}: pruning to about {100 * args.keep:.0f}% of the terms, max sensor "
              f"error (px) against the exact tracer, {args.samples} landing rays")
        print("| path | degree | method | level | terms | max px | max px after refit |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['path']} | {r['degree']} | {r['method']} | {r['level']} | "
                  f"{r['terms']} | {r['max_px']:.3f} | {r['refit_max_px']:.3f} |")
        return 0
    rows = refit_rows(lens, paths, args.degree, samples=args.samples, progress=_say(args))
    print(f"{lens.name}: max sensor error (px) of the Taylor polynomial and of its refit, "
          f"{args.samples} landing rays")
    head = " | ".join(f"Taylor {d} | refit {d} | gain {d}" for d in args.degree)
    print(f"| path | {head} |")
    print("|---|" + "---|" * (3 * len(args.degree)))
    for r in rows:
        cells = " | ".join(f"{r[f'taylor{d}']:.3f} | {r[f'refit{d}']:.3f} | "
                           f"{r[f'gain{d}']:.0f}x" for d in args.degree)
        print(f"| {r['path']} | {cells} |")
    return 0


def register(sub) -> None:
    p = sub.add_parser("report", help="markdown accuracy tables: pruning methods at equal "
                                      "term counts, or Taylor against refit")
    p.add_argument("table", choices=("pruning", "refit"))
    p.add_argument("lens", help="bundled lens name or path")
    p.add_argument("--degree", type=lambda t: parse_int_list(t, "--degree",
                                                             lambda v: 1 <= v <= MAX_DEGREE,
                                                             f"degrees 1..{MAX_DEGREE}"),
                   default=[3, 5], help="degrees (default 3,5)")
    p.add_argument("--ghosts", nargs="+", default=["all"], metavar="SEL",
                   help="paths as in flaregen accuracy (default: primary and 2-bounce ghosts)")
    p.add_argument("--keep", type=unit_fraction, default=0.6,
                   help="pruning target: this fraction of the terms (default 0.6)")
    p.add_argument("--samples", type=positive_int, default=5000,
                   help="landing rays per measurement")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(run=_report)
