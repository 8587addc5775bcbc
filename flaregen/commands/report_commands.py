"""``flaregen report pruning|refit|coating|ghosts LENS``: accuracy and coating tables, as
markdown (and, with ``--json``, the rows for the documentation's measurement pages), and a
lens's ghosts ranked with a contact sheet."""

from __future__ import annotations

import sys

from ..bench.accuracy import pruning_rows, refit_rows
from ..bench.machine import write_json
from ..lens import load_lens
from ..options import parse_ghost_selection
from ..settings import add_options
from . import LENS_HELP

__all__ = ["register"]


def _say(args):
    return None if args.quiet else (lambda text: print(f"report: {text}", file=sys.stderr))


def _coating_report(args, lens) -> int:
    import numpy as np

    from ..bench.coating import coating_rows
    from ..render.exposure import auto_exposure_ev
    from ..render.images import tone_map, write_png

    rows, images = coating_rows(lens, progress=_say(args))
    print(f"{lens.name}: ghost hues with coatings at normal incidence against at each ray's "
          "angle (circular std of the ghosts' mean hues; median over ghosts of the "
          "luminance-weighted std of their pixels' hues)")
    print("| scene | reflectance | ghosts | hue std across ghosts | hue std within a ghost "
          "(median) | median saturation | ghost power vs normal |")
    print("|---|---|---|---|---|---|---|")
    base = {}
    for r in rows:
        base.setdefault(r["scene"], r["power"])
        print(f"| {r['scene']} | {r['model']} | {r['ghosts']} | {r['across_std_deg']:.1f} deg | "
              f"{r['within_median_deg']:.1f} deg | {r['median_saturation']:.2f} | "
              f"{r['power'] / base[r['scene']]:.3f} |")
    _write(args, lens, rows)
    if args.png:
        strips = []
        for normal, angle in images:
            exposure = 2.0 ** auto_exposure_ev(angle, angle)
            strips.append(np.concatenate([tone_map(normal, exposure), tone_map(angle, exposure)],
                                         axis=1))
        write_png(args.png, np.concatenate(strips, axis=0))
        print(f"wrote {args.png}: per row a scene, normal incidence left, angle right",
              file=sys.stderr)
    return 0


def _write(args, lens, rows) -> None:
    if args.json:
        write_json(args.json, {"table": args.table, "lens": lens.name, "rows": rows,
                               "settings": {"degrees": getattr(args, "degree", None),
                                            "samples": args.samples, "keep": args.keep}},
                   command=args.argv)
        print(f"wrote {args.json}", file=sys.stderr)


def _report(args) -> int:
    from .render_commands import check_output_path

    for flag, value, suffix in (("--json", args.json, ".json"), ("--png", args.png, ".png")):
        if value is not None:  # checked before the report runs, not after
            check_output_path(value, flag, suffix)
    lens = load_lens(args.lens)
    if args.table == "coating":
        return _coating_report(args, lens)
    paths = parse_ghost_selection(args.select, lens)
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
        _write(args, lens, rows)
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
    _write(args, lens, rows)
    return 0


def _ghost_report(args) -> int:
    from ..render.ghost_report import ghost_sheet, ranking_rows
    from .lens_commands import ranking_of
    from .render_commands import check_output_path

    out = check_output_path(args.png, "--png", ".png")
    ranking, lens = ranking_of(args)
    rows = ranking_rows(lens, ranking)
    print(f"{lens.name}: ghosts by the energy each puts on the sensor (a 160 px render of "
          f"every ghost, {ranking.seconds:.2f} s)")
    print("| rank | ghost | reflects at | share of the ghost energy | peak vs brightest | "
          "Fresnel estimate (rank) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['rank']} | {', '.join(map(str, r['ghost']))} | {r['surfaces']} | "
              f"{100 * r['share']:.2f} % | {r['peak']:.3f} | {r['fresnel']:.2e} "
              f"({r['fresnel_rank']}) |")
    ghost_sheet(ranking, out, args.columns)
    print(f"wrote {out}: every ghost's image, brightest first, at one exposure",
          file=sys.stderr)
    return 0


def register(sub) -> None:
    from .lens_commands import add_ranking_arguments

    report = sub.add_parser("report", help="markdown tables: pruning methods at equal term "
                            "counts, Taylor against refit, coatings at normal incidence against "
                            "at the ray's angle, a lens's ghosts ranked with a contact sheet")
    tables = report.add_subparsers(dest="table", metavar="TABLE", required=True)
    for table, text in (("pruning", "pruning methods at equal term counts"),
                        ("refit", "the Taylor polynomial against its refit"),
                        ("coating", "coatings at normal incidence against at the ray's angle")):
        p = tables.add_parser(table, help=text)
        _table_arguments(p)
    p = tables.add_parser("ghosts", help="every ghost ranked by the energy it puts on the "
                          "sensor, with its surfaces, and a contact sheet of their images")
    add_ranking_arguments(p)
    add_options(p, ("sheet_png", "columns"), defaults=True)
    p.set_defaults(run=_ghost_report)


def _table_arguments(p) -> None:
    p.add_argument("lens", help=LENS_HELP)
    add_options(p, ("report_degrees", "paths", "keep", "report_samples"), defaults=True)
    add_options(p, ("coating_png", "json", "quiet"))
    p.set_defaults(run=_report)
