"""``flaregen lenses``, ``flaregen info LENS`` and ``flaregen ghosts LENS``."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import OptionError
from ..ghosts import enumerate_ghosts, path_transmission
from ..lens import bundled_lenses, load_lens
from ..lens.adjust import f_number
from ..lens.paraxial import efl_and_bfl
from ..settings import add_options

__all__ = ["register"]


def _lenses(args) -> int:
    if args.db is None:
        for name, description in bundled_lenses().items():
            print(f"{name:16s} {description}")
        return 0
    from ..lens.lensdb import read_lensdb

    entries = read_lensdb(Path(args.db))
    for e in entries:
        state = "ok" if e.error is None else f"refused: {e.error}"
        print(f"{e.name:48s} {state}")
    good = sum(e.error is None for e in entries)
    print(f"{good} of {len(entries)} lenses load; render one with --lens '{args.db}#NAME'")
    return 0


def _convert(args) -> int:
    from ..lens.spec import _read_bytes
    from ..lens.writer import zmx_to_toml
    from .render_commands import check_output_path

    source = Path(args.file)
    if source.suffix.lower() != ".zmx":
        raise OptionError(f"{source}: convert reads Zemax .zmx files")
    out = check_output_path(args.out, "-o/--out", ".toml")
    text = zmx_to_toml(_read_bytes(source), str(source))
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


def _ghosts(args) -> int:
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
    for ghost, intensity in sorted(rows, key=lambda r: -r[1]) if args.sort else rows:
        print(f"{ghost!s:>16} {ghost.bounces:7d} {intensity:11.4e} {intensity / top:9.4f}")
    return 0


def _bounce_list(text: str) -> list[int]:
    from ..options import parse_int_list
    return parse_int_list(text, "--bounces", allowed=lambda v: v in (2, 4, 6),
                          accepted="2, 4 or 6, each once, e.g. 2 or 2,4", unique=True)


def register(sub) -> None:
    p = sub.add_parser("lenses", help="list the bundled lenses (or the lenses of a database)")
    p.add_argument("--db", default=None, metavar="FILE.json",
                   help="list the lenses of a patent lens database (JSON) instead")
    p.set_defaults(run=_lenses)

    p = sub.add_parser("convert", help="convert a Zemax .zmx lens file to flaregen's TOML")
    p.add_argument("file", help="the .zmx file (UTF-16 or latin-1)")
    p.add_argument("-o", "--out", required=True, help="the .toml file to write")
    p.set_defaults(run=_convert)

    p = sub.add_parser("info", help="print a lens's prescription and first-order data")
    p.add_argument("lens", help="bundled lens name or path to a .toml / .fx file")
    p.set_defaults(run=_info)

    p = sub.add_parser("ghosts", help="enumerate a lens's ghosts with intensity estimates")
    p.add_argument("lens", help="bundled lens name or path to a .toml / .fx file")
    p.add_argument("--bounces", type=_bounce_list, default=[2],
                   help="numbers of reflections, comma separated (default 2)")
    add_options(p, ("wavelength",), defaults=True)
    p.add_argument("--sort", action="store_true", help="sort by intensity, brightest first")
    p.set_defaults(run=_ghosts)
