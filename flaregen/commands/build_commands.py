"""``flaregen generate LENS`` (emit C++) and ``flaregen build LENS|DIR`` (compile and cache)."""

from __future__ import annotations

import os
from pathlib import Path

from ..build import build
from ..build.autoform import resolve_forms
from ..codegen import GeneratedSources, generate
from ..errors import OptionError
from ..kernels import lens_kernels
from ..lens import load_lens
from ..lens.adjust import kernel_lens
from ..progress import Progress
from ..settings import KERNEL_OPTIONS, add_options, kernel_passes, values_from_args
from . import LENS_HELP

__all__ = ["register", "sources_for_lens"]


def sources_for_lens(lens_name: str, values: dict, out=None, fit_light=None,
                     target_px: float = 0.1, piecewise: bool = False,
                     progress: bool = False, cache=None) -> GeneratedSources:
    """Systems of a lens by the kernel options, generated (and written to ``out`` if given);
    with ``fit_light`` (field angles in degrees) the per-light kernels of that light, with
    ``piecewise`` pieces over positions and directions (:mod:`flaregen.fitting.perlight`), both
    fitted to ``target_px``. Form ``auto`` is chosen per kernel through the build cache
    ``cache`` (:mod:`flaregen.build.autoform`), and the choice is printed."""
    lens = kernel_lens(load_lens(lens_name), values["focus"])
    if fit_light is not None or piecewise:
        systems = _fitted_systems(lens, values, fit_light, target_px, progress)
    else:
        systems = lens_kernels(lens, degree=values["degree"], bounces=values["bounces"],
                               wavelengths=values["wavelengths"], layout=values["layout"],
                               prune=kernel_passes(values["prune"], values["refit"]))
    forms, choice = resolve_forms(systems, values["form"], values["dtype"], cache_dir=cache)
    if choice is not None:
        print(choice.describe())
    return generate(systems, form=forms, dtype=values["dtype"], out=out)


def _fitted_systems(lens, values: dict, fit_light, target_px: float, progress: bool) -> dict:
    from ..fitting.fitdata import light_direction
    from ..fitting.perlight import check_fitted_options, per_light_kernels, piecewise_kernels
    from ..kernels import lens_paths, render_wavelengths

    check_fitted_options("--fit-light" if fit_light is not None else "--piecewise",
                         values["layout"], values["prune"], values["refit"])
    paths = lens_paths(lens, True, values["bounces"])
    wls = render_wavelengths(values["wavelengths"])
    with Progress(len(paths), "fit", enabled=progress) as bar:
        def report(done, total, label):
            bar.advance(done - bar.done, label)

        if fit_light is not None:
            direction = light_direction(lens, fit_light) * lens.field_sine
            return per_light_kernels(lens, direction, paths, wls, target_px, report=report)
        return piecewise_kernels(lens, paths, wls, target_px, report=report)


def _fitted_arguments(p) -> None:
    add_options(p.add_mutually_exclusive_group(), ("fit_light", "pieces"))
    add_options(p, ("target_px",), defaults=True)


def check_output_folder(text: str, what: str) -> Path:
    """A folder to write into: created if missing; refuses a file, an empty name or a place
    that cannot be written, before any work is done."""
    if not text or not text.strip():
        raise OptionError(f"{what}: the folder name is empty")
    folder = Path(text)
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"{what}: {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError(f"{what}: cannot create {folder}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK):
        raise OptionError(f"{what}: cannot write into {folder}: permission denied")
    return folder


def _generate(args) -> int:
    check_output_folder(args.out, "--out")
    values = values_from_args(args, KERNEL_OPTIONS)
    sources = sources_for_lens(args.lens, values, out=args.out, fit_light=args.fit_light,
                               target_px=args.target_px, piecewise=args.piecewise,
                               progress=not args.quiet)
    terms = sum(sum(k.terms_per_output) for k in sources.kernels)
    print(f"generated {len(sources.kernels)} {_forms(sources.kernels)} {values['dtype']} "
          f"kernels ({terms} terms) in {len(sources.files)} files under "
          f"{Path(args.out).resolve()}")
    return 0


def _forms(kernels) -> str:
    """The kernels' forms: ``horner``, or ``invariant 300 + horner 252`` when mixed."""
    tally: dict[str, int] = {}
    for k in kernels:
        tally[k.form] = tally.get(k.form, 0) + 1
    if len(tally) == 1:
        return next(iter(tally))
    return " + ".join(f"{form} {n}" for form, n in sorted(tally.items(), key=lambda t: -t[1]))


def _sources_from_dir(folder: Path) -> GeneratedSources:
    files = sorted(folder.glob("*.cpp"))
    if not (folder / "registry.cpp").is_file():
        raise OptionError(f"{folder}: not a folder of generated sources (no registry.cpp)")
    return GeneratedSources(tuple((f.name, f.read_text("utf-8")) for f in files))


def _build(args) -> int:
    target = Path(args.lens)
    if target.is_dir():
        sources = _sources_from_dir(target)
    else:
        sources = sources_for_lens(args.lens, values_from_args(args, KERNEL_OPTIONS),
                                   fit_light=args.fit_light, target_px=args.target_px,
                                   piecewise=args.piecewise, progress=not args.quiet,
                                   cache=args.cache)
    with Progress(len(sources.files) + 1, "build", enabled=not args.quiet) as bar:
        def report(done, total, label):
            bar.total = max(total, 1)
            bar.advance(done - bar.done, label)
        module = build(sources, cache_dir=args.cache, progress=report)
    how = "cache hit" if module.from_cache else f"compiled in {module.build_seconds:.1f} s"
    print(f"built {len(module.kernels)} kernels into {module.path} ({how}; key {module.key[:16]})")
    print(f"forms: {_forms(module.kernels)}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("generate", help="emit the C++ kernels of a lens")
    p.add_argument("lens", help=LENS_HELP)
    add_options(p, KERNEL_OPTIONS)
    add_options(p, ("generate_out",), defaults=True)
    add_options(p, ("quiet",))
    _fitted_arguments(p)
    p.set_defaults(run=_generate)

    p = sub.add_parser("build", help="compile a lens's kernels (or a folder of generated "
                                     "sources) into a cached native module")
    p.add_argument("lens", help=LENS_HELP + ", or a folder from flaregen generate")
    add_options(p, (*KERNEL_OPTIONS, "cache", "quiet"))
    _fitted_arguments(p)
    p.set_defaults(run=_build)
