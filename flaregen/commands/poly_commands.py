"""``flaregen accuracy LENS``: Taylor (and pruned/refitted) error against the exact tracer."""

from __future__ import annotations

from ..accuracy import measure_accuracy
from ..lens import load_lens
from ..options import parse_ghost_selection, parse_int_list
from ..poly.transfer import MAX_DEGREE, ghost_system
from ..progress import Progress

__all__ = ["register"]


def _degrees(text: str) -> list[int]:
    return parse_int_list(text, "--degree", allowed=lambda v: 1 <= v <= MAX_DEGREE,
                          accepted=f"degrees 1..{MAX_DEGREE}, e.g. 3,5,7")


def _accuracy(args) -> int:
    lens = load_lens(args.lens)
    paths = parse_ghost_selection(args.ghosts, lens)
    rows = []
    with Progress(len(paths) * len(args.degree), "accuracy", enabled=not args.quiet) as bar:
        for ghost in paths:
            for degree in args.degree:
                system = ghost_system(lens, ghost, degree, args.wavelength)
                rows.append(measure_accuracy(system, samples=args.samples, seed=args.seed))
                bar.advance()
    pixel_um = lens.sensor.pixel_mm * 1e3
    print(f"{lens.name}: Taylor polynomial vs exact tracer at {args.wavelength:g} nm, "
          f"sensor positions of rays that land (1 px = {pixel_um:.4g} um)")
    print(f"{'path':>14} {'deg':>3} {'terms':>6} {'rays':>7} {'landed':>7} {'max um':>10} "
          f"{'rms um':>10} {'max px':>9} {'rms px':>9}")
    for r in rows:
        print(f"{r.path:>14} {r.degree:3d} {r.terms:6d} {r.samples:7d} "
              f"{100 * r.landing_fraction:6.2f}% {r.max_um:10.3f} {r.rms_um:10.3f} "
              f"{r.max_px:9.3f} {r.rms_px:9.3f}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("accuracy", help="sensor error of the ghost polynomials against the "
                                        "exact tracer")
    p.add_argument("lens", help="bundled lens name or path to a .toml / .fx file")
    p.add_argument("--degree", type=_degrees, default=[1, 3, 5, 7],
                   help="polynomial degrees, comma separated (default 1,3,5,7)")
    p.add_argument("--ghosts", nargs="+", default=["all"], metavar="SEL",
                   help="paths: 'all' (primary and every 2-bounce ghost, the default), "
                        "'primary', 'bounces:4', or reflections such as 2,0")
    p.add_argument("--wavelength", type=float, default=550.0, help="nm (default 550)")
    p.add_argument("--samples", type=int, default=20000,
                   help="landing rays per row (default 20000)")
    p.add_argument("--seed", type=int, default=1_000_003, help="sampling seed")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(run=_accuracy)
