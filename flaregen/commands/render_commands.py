"""``flaregen render`` (the main job) and ``flaregen compare A.exr B.exr``."""

from __future__ import annotations

from pathlib import Path

from ..options import parse_float_list
from ..render import (
    PointLight,
    compare_images,
    difference_image,
    read_exr,
    render_scene,
    tone_map,
    write_exr,
    write_png,
)
from ..settings import RENDER_OPTIONS, add_options, values_from_args

__all__ = ["register"]


def _light(text: str) -> PointLight:
    values = parse_float_list(text, "--light")
    if len(values) not in (2, 3):
        import argparse
        raise argparse.ArgumentTypeError(f"--light: expected THETA_X,THETA_Y[,INTENSITY] in "
                                         f"degrees, got {text!r}")
    return PointLight(*values)


def _render(args) -> int:
    values = values_from_args(args, RENDER_OPTIONS)
    source = args.light if args.light else args.source
    result = render_scene(args.lens, source, progress=not args.quiet, **values)
    out = Path(args.out)
    write_exr(out, result.image, result.metadata)
    png = Path(args.png) if args.png else out.with_suffix(".png")
    write_png(png, tone_map(result.image))
    s = result.stats
    print(f"wrote {out} and {png}: {result.image.shape[1]}x{result.image.shape[0]}, "
          f"{result.metadata['lens']}, {len(result.metadata['paths'].split(';'))} paths x "
          f"{values['wavelengths']} wavelengths, {result.metadata['mode']}")
    print(f"time {s['wall_seconds']:.2f} s (setup {s['setup_seconds']:.2f} s, render "
          f"{s['native_seconds']:.2f} s of which kernels {s['kernel_seconds']:.2f} s "
          f"summed over {s['threads']} threads); {s['evaluated'] + s['prepass']} evaluations, "
          f"{100 * s['ghost_landing_share']:.1f}% of ghost evaluations land")
    return 0


def _compare(args) -> int:
    a, b = read_exr(args.a), read_exr(args.b)
    m = compare_images(a, b)
    print(f"{args.a} vs {args.b} (reference, max {m.reference_max:.4g}):")
    print(f"  L1 {m.l1:.6g}   L2 {m.l2:.6g}   L-infinity {m.linf:.6g}   cosine {m.cosine:.6f}")
    write_exr(args.diff, difference_image(a, b), {"difference_of": f"{args.a} - {args.b}"})
    print(f"  difference image: {args.diff}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("render", help="render a lens flare into an EXR (and a PNG preview)")
    p.add_argument("--lens", default="doublet", help="bundled lens name or .toml / .fx file "
                                                     "(default: doublet)")
    p.add_argument("--source", default=None, help="HDR source image (.exr); default: the "
                                                  "bundled yellowish spot")
    p.add_argument("--light", action="append", type=_light, metavar="TX,TY[,I]",
                   help="a point light at field angles (degrees) and intensity; repeatable; "
                        "replaces --source")
    add_options(p, RENDER_OPTIONS)
    p.add_argument("--out", default="flare.exr", help="output EXR (default: flare.exr)")
    p.add_argument("--png", default=None, help="preview PNG (default: the EXR's name .png)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(run=_render)

    p = sub.add_parser("compare", help="image metrics (L1, L2, L-infinity, cosine) of A "
                                       "against the reference B, and a difference image")
    p.add_argument("a", help="image to judge (.exr)")
    p.add_argument("b", help="reference image (.exr)")
    p.add_argument("--diff", default="difference.exr", help="difference image to write "
                                                            "(default: difference.exr)")
    p.set_defaults(run=_compare)
