"""``flaregen accuracy LENS``: Taylor (and pruned/refitted) error against the exact tracer."""

from __future__ import annotations

from ..accuracy import measure_accuracy
from ..errors import OptionError
from ..lens import load_lens
from ..lens.adjust import adjusted
from ..options import parse_ghost_selection
from ..passes import apply_passes, parse_pass
from ..poly.transfer import ghost_system
from ..progress import Progress
from ..settings import add_options
from . import LENS_HELP
from .piecewise_commands import add_arguments as piecewise_arguments

__all__ = ["register"]


def pass_specs(args) -> list:
    """The --prune/--refit options as an ordered list of pass specs."""
    specs = [parse_pass(text) for text in args.prune or []]
    if args.refit:
        specs.append(parse_pass(f"refit:{args.refit_samples}"))
    return specs


def _accuracy(args) -> int:
    lens = adjusted(load_lens(args.lens), args.fstop, args.focus)
    paths = parse_ghost_selection(args.select, lens)
    specs = pass_specs(args)
    if args.piecewise or args.fit_light is not None:
        from .piecewise_commands import run_piecewise

        if specs:
            raise OptionError("--piecewise and --fit-light fit their own pieces; drop "
                              "--prune/--refit")
        return run_piecewise(args, lens, paths)
    label = "+".join(str(s) for s in specs)
    rows = []
    with Progress(len(paths) * len(args.degree), "accuracy", enabled=not args.quiet) as bar:
        for ghost in paths:
            for degree in args.degree:
                system = ghost_system(lens, ghost, degree, args.wavelength)
                rows.append(("taylor", measure_accuracy(system, samples=args.samples,
                                                        seed=args.seed)))
                if specs:
                    processed = apply_passes(system, specs, lens=lens)
                    rows.append((label, measure_accuracy(processed, samples=args.samples,
                                                         seed=args.seed)))
                bar.advance()
    pixel_um = lens.sensor.pixel_mm * 1e3
    print(f"{lens.name}: polynomial vs exact tracer at {args.wavelength:g} nm, sensor "
          f"positions of rays that pass and land (1 px = {pixel_um:.4g} um)")
    width = max(len(name) for name, _ in rows)
    print(f"{'path':>10} {'deg':>3} {'system':<{width}} {'terms':>6} {'rays':>7} {'landed':>7} "
          f"{'max um':>10} {'rms um':>10} {'max px':>9} {'rms px':>9}")
    for name, r in rows:
        print(f"{r.path:>10} {r.degree:3d} {name:<{width}} {r.terms:6d} {r.samples:7d} "
              f"{100 * r.landing_fraction:6.2f}% {r.max_um:10.3f} {r.rms_um:10.3f} "
              f"{r.max_px:9.3f} {r.rms_px:9.3f}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("accuracy", help="sensor error of the ghost polynomials against the "
                                        "exact tracer")
    p.add_argument("lens", help=LENS_HELP)
    add_options(p, ("degrees", "paths", "wavelength", "accuracy_samples", "accuracy_seed"),
                defaults=True)
    add_options(p, ("prune", "refit", "fstop", "focus"))
    add_options(p, ("refit_samples",), defaults=True)
    add_options(p, ("quiet",))
    piecewise_arguments(p)
    p.set_defaults(run=_accuracy)
