"""``flaregen render`` (the main job) and ``flaregen compare A.exr B.exr``."""

from __future__ import annotations

import math
import os
from pathlib import Path

from ..errors import OptionError
from ..render import (
    compare_images,
    difference_image,
    read_exr,
    render_scene,
    write_exr,
)
from ..render.default_source import DEFAULT_SCENE
from ..settings import (
    OUTPUT_OPTIONS,
    RENDER_GROUPS,
    RENDER_OPTIONS,
    add_options,
    given_options,
    values_from_args,
)
from .lights import add_light_arguments, lights_from_args

__all__ = ["check_output_path", "register"]


def check_output_path(text: str, what: str, suffix: str | None = None) -> Path:
    """An output file path that can be written: refuses an empty name, a folder, a missing or
    read-only parent folder, before any work is done."""
    if not text or not text.strip():
        raise OptionError(f"{what}: the file name is empty")
    path = Path(text)
    if path.is_dir():
        raise OptionError(f"{what}: {path} is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OptionError(f"{what}: the folder {parent} does not exist (or is not a folder)")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise OptionError(f"{what}: cannot write {path}: permission denied or read-only")
    if suffix is not None and path.suffix.lower() != suffix:
        raise OptionError(f"{what}: {path} must end in {suffix}")
    return path


def _outputs(args) -> tuple[Path, Path]:
    out = check_output_path(args.out, "--out", ".exr")
    png = check_output_path(args.png if args.png is not None else str(out.with_suffix(".png")),
                            "--png", ".png")
    if png.resolve() == out.resolve():
        raise OptionError(f"--png {png} would overwrite the EXR; give another file name")
    return out, png


def _render(args) -> int:
    out, png = _outputs(args)
    scene = DEFAULT_SCENE if args.lens is None else {}
    values = values_from_args(args, RENDER_OPTIONS, defaults=scene)
    output = values_from_args(args, OUTPUT_OPTIONS)
    lens = scene["lens"] if args.lens is None else args.lens
    lights = lights_from_args(args, lens, values, args.lenient)
    source = lights if lights else args.source
    result = render_scene(lens, source, progress=not args.quiet, lenient=args.lenient,
                          **values)
    saved = result.save(out, png, **output)
    s = result.stats
    given = sorted(given_options(args, RENDER_OPTIONS))
    layers = len(result.layers)
    print(f"wrote {out} and {png}: {result.image.shape[1]}x{result.image.shape[0]}, "
          f"{result.metadata['lens']}, {len(result.metadata['paths'].split(';'))} paths x "
          f"{values['wavelengths']} wavelengths, {result.metadata['method']}"
          f"{', ' + str(layers) + ' layers' if layers else ''}; exposure "
          f"{saved.exposure_ev:+.2f} EV{' (auto)' if args.exposure is None else ''}, "
          f"pixel scale 2^{round(math.log2(saved.pixel_scale))}")
    if output["half"]:
        kept = ", ".join(saved.float_layers) or "none"
        print(f"half floats; kept as float (beyond what half floats hold): {kept}")
    if args.lens is None and not given:
        print("scene: the default (" + ", ".join(f"{k} {v}" for k, v in scene.items()) + ")")
    print(f"time {s['wall_seconds']:.2f} s (setup {s['setup_seconds']:.2f} s, render "
          f"{s['native_seconds']:.2f} s; kernels {s['kernel_seconds']:.2f} s, raster "
          f"{s['raster_seconds']:.2f} s summed over {s['threads']} threads); "
          f"{s['evaluated'] + s['prepass']} evaluations, {s['triangles']} triangles")
    return 0


def _compare(args) -> int:
    diff = check_output_path(args.diff, "--diff", ".exr")
    a, b = read_exr(args.a), read_exr(args.b)
    m = compare_images(a, b)
    print(f"{args.a} vs {args.b} (reference, max {m.reference_max:.4g}):")
    print(f"  L1 {m.l1:.6g}   L2 {m.l2:.6g}   L-infinity {m.linf:.6g}   cosine {m.cosine:.6f}")
    write_exr(diff, difference_image(a, b), {"difference_of": f"{args.a} - {args.b}"})
    print(f"  difference image: {diff}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("render", help="render a lens flare into an EXR (and a PNG preview)",
                       description="Render a lens flare. Without --lens, the default scene: "
                       + ", ".join(f"{k} {v}" for k, v in DEFAULT_SCENE.items())
                       + ", a point light at (5, 2.5) deg. With --lens, that lens as its file "
                       "describes it; its default source is the bundled spot for the seed's "
                       "doublet, a point light otherwise.")
    groups = {title: p.add_argument_group(title) for title in RENDER_GROUPS}
    add_options(groups["lens and optics"], ("lens", "lenient"))
    add_options(groups["light and scene"], ("source",))
    add_light_arguments(groups["light and scene"])
    for title, names in RENDER_GROUPS.items():
        add_options(groups[title], names)
    add_options(groups["output"], ("out", "png"), defaults=True)
    add_options(groups["output"], ("quiet",))
    p.set_defaults(run=_render)

    p = sub.add_parser("compare", help="image metrics (L1, L2, L-infinity, cosine) of A "
                                       "against the reference B, and a difference image")
    p.add_argument("a", help="image to judge (.exr)")
    p.add_argument("b", help="reference image (.exr)")
    add_options(p, ("diff",), defaults=True)
    p.set_defaults(run=_compare)
