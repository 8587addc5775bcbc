"""``flaregen lenses``, ``flaregen info LENS`` and ``flaregen ghosts LENS``."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import OptionError
from ..ghosts import enumerate_ghosts, path_transmission
from ..lens import bundled_lenses, load_lens
from ..lens.adjust import f_number
from ..lens.paraxial import efl_and_bfl
from ..settings import add_options, values_from_args
from . import LENS_HELP

__all__ = ["register"]


def _lenses(args) -> int:
    if args.db is None:
        for name, description in bundled_lenses().items():
            print(f"{name:16s} {description}")
        return 0
    from ..lens.formats.lensdb import read_lensdb

    entries = read_lensdb(Path(args.db))
    for e in entries:
        state = "ok" if e.error is None else f"refused: {e.error}"
        print(f"{e.name:48s} {state}")
    good = sum(e.error is None for e in entries)
    print(f"{good} of {len(entries)} lenses load; render one with --lens '{args.db}#NAME'")
    return 0


def _convert(args) -> int:
    from ..lens.formats.files import read_bytes
    from ..lens.formats.writer import zmx_to_toml
    from .render_commands import check_output_path

    source = Path(args.file)
    if source.suffix.lower() != ".zmx":
        raise OptionError(f"{source}: convert reads Zemax .zmx files")
    out = check_output_path(args.out, "-o/--out", ".toml")
    text = zmx_to_toml(read_bytes(source), str(source))
    out.write_text(text, "utf-8")
    lens = load_lens(str(out))
    print(f"wrote {out}: {len(lens.surfaces)} surfaces, EFL {lens.efl:.4f} mm, "
          f"f/{f_number(lens):.3g}")
    return 0


def _info(args) -> int:
    lens = load_lens(args.lens)
    print(f"{lens.name}: {lens.description}  [{lens.source}]")
    print(f"{'#':>3} {'radius':>10} {'thickness':>10} {'medium':>14} {'n(550)':>8} "
          f"{'semi-ap':>8}")
    for i, s in enumerate(lens.surfaces):
        radius = "inf" if math.isinf(s.radius) else f"{s.radius:.3f}"
        stop = "  stop" if s.is_stop else ""
        print(f"{i:3d} {radius:>10} {s.thickness:10.3f} {s.medium.name:>14} "
              f"{float(s.medium.index(550.0)):8.5f} {s.semi_aperture:8.3f}{stop}")
    curv = [s.curvature for s in lens.surfaces]
    thick = [s.thickness for s in lens.surfaces]
    for wl in (550.0, 587.56):
        efl, bfl = efl_and_bfl(curv, thick, lens.indices(wl))
        print(f"EFL {efl:.4f} mm, BFL {bfl:.4f} mm at {wl:g} nm")
    print(f"sensor plane z = {lens.sensor_z:.4f} mm; sensor {lens.sensor.width_mm:g} mm, "
          f"{lens.sensor.width_px}x{lens.sensor.height_px} px")
    print(f"input domain: entrance radius {lens.entrance_radius:.3f} mm, "
          f"field {lens.field_angle_deg:.3f} deg (half-diagonal)")
    print(f"f-number f/{f_number(lens):.3g} (EFL / paraxial entrance pupil diameter)")
    return 0


RANK_OPTIONS = ("fstop", "focus", "coating", "blades", "fresnel", "wavelengths", "degree",
                "select")


def ranking_of(args):
    """The ranking render of ``args.lens`` as a ``ghosts --sort`` / ``report ghosts`` command
    line describes it (its lights, stop, coatings, ghosts), and the lens it used."""
    from ..kernels import lens_paths, ranking_candidates
    from ..render.ranking import rank_ghosts
    from .lights import lights_from_args

    values = values_from_args(args, RANK_OPTIONS)
    lens = load_lens(args.lens)
    count = len(lens_paths(lens, False, args.bounces, select=ranking_candidates(values["select"])))
    if count > MAX_RANKED:
        raise OptionError(f"{count} ghosts to rank (bounces {args.bounces}); accepted: at most "
                          f"{MAX_RANKED}: choose some with --ghosts top:N or --bounces 2")
    lights = lights_from_args(args, args.lens, values)
    return rank_ghosts(lens, lights, bounces=tuple(args.bounces), progress=not args.quiet,
                       **values), lens


MAX_RANKED = 256


def _sorted_ghosts(args) -> int:
    from ..render.ghost_report import ranking_rows

    ranking, lens = ranking_of(args)
    rows = ranking_rows(lens, ranking)
    dark = sum(1 for r in rows if r["energy"] <= 0)
    print(f"{lens.name}: {len(rows)} ghosts by the energy each puts on the sensor (a 160 px "
          f"render, {args.wavelengths or 12} wavelengths, {ranking.seconds:.2f} s); share of "
          "the ghost energy, peak against the brightest ghost's, the Fresnel estimate and "
          "its rank")
    print(f"{'rank':>4} {'ghost':>12} {'share':>7} {'peak':>6} {'Fresnel':>9} {'(rank)':>6}  "
          "reflects at")
    for r in rows:
        print(f"{r['rank']:4d} {r['ghost']!s:>12} {100 * r['share']:6.2f}% "
              f"{r['peak']:6.3f} {r['fresnel']:9.2e} {'(' + str(r['fresnel_rank']) + ')':>6}  "
              f"{r['surfaces']}")
    print(f"{dark} of {len(rows)} ghosts put no energy on the sensor")
    return 0


def _ghosts(args) -> int:
    if args.sort:
        return _sorted_ghosts(args)
    lens = load_lens(args.lens)
    rows = []
    for bounces in args.bounces:
        for ghost in enumerate_ghosts(lens, bounces):
            rows.append((ghost, path_transmission(lens, ghost, args.wavelength)))
    primary = path_transmission(lens, None, args.wavelength)
    print(f"{lens.name}: {len(rows)} ghosts; primary path transmits {primary:.4f} "
          f"at {args.wavelength:g} nm (normal incidence)")
    print(f"{'ghost':>16} {'bounces':>7} {'intensity':>11} {'relative':>9}")
    top = max((r[1] for r in rows), default=1.0)
    for ghost, intensity in rows:
        print(f"{ghost!s:>16} {ghost.bounces:7d} {intensity:11.4e} {intensity / top:9.4f}")
    print("(Fresnel estimates at normal incidence; --sort ranks the ghosts by the energy each "
          "puts on the sensor)")
    return 0


def add_ranking_arguments(p) -> None:
    """The lens and the scene of a ranking (``ghosts``, ``report ghosts``)."""
    from .lights import add_light_arguments

    p.add_argument("lens", help=LENS_HELP)
    add_options(p, ("rank_bounces",), defaults=True)
    add_light_arguments(p)
    add_options(p, (*RANK_OPTIONS, "quiet"))


def register(sub) -> None:
    p = sub.add_parser("lenses", help="list the bundled lenses (or the lenses of a database)")
    add_options(p, ("db",))
    p.set_defaults(run=_lenses)

    p = sub.add_parser("convert", help="convert a Zemax .zmx lens file to flaregen's TOML")
    p.add_argument("file", help="the .zmx file (UTF-16 or latin-1)")
    add_options(p, ("convert_out",))
    p.set_defaults(run=_convert)

    p = sub.add_parser("info", help="print a lens's prescription and first-order data")
    p.add_argument("lens", help=LENS_HELP)
    p.set_defaults(run=_info)

    p = sub.add_parser("ghosts", help="a lens's ghosts with their Fresnel estimates, or ranked "
                                      "by the energy each puts on the sensor (--sort)")
    add_ranking_arguments(p)
    add_options(p, ("wavelength",), defaults=True)
    add_options(p, ("sort",))
    p.set_defaults(run=_ghosts)
