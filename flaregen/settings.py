"""The one table of user options (name, type, default, help), shared by the CLI and the API.

:data:`OPTIONS` lists every option of kernel generation and rendering once. The API's
:class:`~flaregen.render.RenderSettings` takes its defaults from it; the CLI adds argparse
flags from it (:func:`add_options`) and reads them back (:func:`values_from_args`).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from .codegen.forms import FORMS
from .codegen.printer import CTYPES
from .errors import OptionError
from .kernels import LAYOUTS
from .lens.glass import WAVELENGTH_RANGE_NM
from .options import parse_int_list
from .poly.transfer import MAX_DEGREE

__all__ = ["COLORSPACE_NAMES", "COMPRESSIONS", "KERNEL_OPTIONS", "MAX_SAMPLES", "OPTIONS",
           "OUTPUT_OPTIONS", "RENDER_GROUPS", "RENDER_OPTIONS", "Option",
           "add_options", "check_values", "given_options", "kernel_passes",
           "values_from_args"]

FORM_CHOICES = (*FORMS, "auto")  # auto: measured per kernel structure (build.autoform)
COMPRESSIONS = ("zip", "piz", "dwaa", "none")  # EXR compressions (render.images)
COLORSPACE_NAMES = ("rec709", "acescg")         # output colour spaces (render.colorspace)
DTYPE_CHOICES = tuple(CTYPES)
LAYOUT_CHOICES = LAYOUTS


@dataclass(frozen=True)
class Option:
    """One option: API keyword ``name``, CLI ``flag``, ``default``, ``help``; ``parse`` turns
    the CLI text into the value (None: a boolean switch; ``append``: repeatable); ``check``
    bounds the value (the same limits for the CLI and the API)."""

    name: str
    flag: str
    default: object
    help: str
    parse: Callable[[str], object] | None = int
    choices: tuple[str, ...] | None = None
    append: bool = False
    metavar: str | None = None
    check: Callable[[object], object] | None = None
    dest: str | None = None  # the argparse attribute, where it differs from ``name``

    @property
    def cli_help(self) -> str:
        """The help text, with the default where the text does not state it."""
        if self.parse is None or "default" in self.help:
            return self.help
        if self.default is None or self.default == ():
            return f"{self.help} (default: none)"
        shown = self.default
        if isinstance(shown, tuple | list):
            shown = ",".join(map(str, shown))
        return f"{self.help} (default: {shown})"

    def cli_type(self):
        """The argparse type: the parser, then the check."""
        if self.check is None or self.parse is None:
            return self.parse
        return _cli(self.check, self.parse)


MAX_SAMPLES = 1_000_000_000
MAX_WAVELENGTHS = 64
MAX_LAYERS = 64
MAX_SEED = 2**63 - 1
MAX_LANDING = 1_000_000  # landing rays of one accuracy measurement or refit
MAX_BENCH_RAYS = 1 << 24
MAX_SIZE = 16384  # image width or height in pixels


def _checked_int(name: str, lo: int, hi: int, accept: str | None = None):
    """A check: an integer in lo..hi (``accept`` describes it in the message)."""
    def check(value):
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise OptionError(f"{name} must be {accept or f'an integer in {lo}..{hi}'}, "
                              f"got {value!r}")
        return value
    return check


def _check_blades(value):
    if isinstance(value, bool) or not isinstance(value, int) or not (
            value == 0 or 3 <= value <= 64):
        raise OptionError(f"blades must be 0 (round) or 3..64, got {value!r}")
    return value


def _check_finite(name: str):
    def check(value):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            raise OptionError(f"{name} must be a finite number, got {value!r}")
        return value
    return check


def _check_positive(name: str):
    finite = _check_finite(name)

    def check(value):
        if finite(value) <= 0:
            raise OptionError(f"{name} must be a positive number, got {value!r}")
        return value
    return check


def _check_threshold(value):
    if not isinstance(value, int | float) or not 0.0 <= value < 1.0:
        raise OptionError(f"threshold must lie in [0, 1), got {value!r}")
    return value


def _check_bounces(value):
    if not value or not set(value) <= {2, 4} or len(set(value)) != len(value):
        raise OptionError(f"bounces must be 2 and/or 4, each once, got {value!r}")
    return tuple(value)


def _check_threads(value):
    if value is None:
        return value
    cores = os.cpu_count() or 1
    return _checked_int("threads", 1, 4 * cores)(value)


def _check_thread_list(value):
    if not isinstance(value, list | tuple) or not value:
        raise OptionError(f"threads must be a list of thread counts, got {value!r}")
    for count in value:
        _check_threads(count)
    return value


def _thread_list(text: str) -> list[int]:
    """``1,all`` -> ``[1, cores]`` (sorted, each once)."""
    out = []
    for token in text.split(","):
        token = token.strip().lower()
        if token == "all":
            out.append(os.cpu_count() or 1)
        elif token:
            out.extend(parse_int_list(token, "--threads", accepted="thread counts or 'all', "
                                      "e.g. 1,all"))
    return sorted(set(out))


def _check_wavelength(value):
    lo, hi = WAVELENGTH_RANGE_NM
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise OptionError(f"wavelength must be a number of nm in {lo:g}..{hi:g}, got {value!r}")
    return value


def _check_days(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not 0 <= value <= 1e6):
        raise OptionError(f"older-than must be a number of days in 0..1e6, got {value!r}")
    return value


def _check_optional_size(name: str):
    inner = _checked_int(name, 1, 16384)

    def check(value):
        return value if value is None else inner(value)
    return check


def _check_select(value):
    from .kernels import selection

    if not isinstance(value, str):
        raise OptionError(f"ghost selection must be text such as top:50, got {value!r}")
    selection(value)  # the grammar only
    return value


def _check_fraction(value):
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
        raise OptionError(f"starburst must be a number in [0, 1], got {value!r}")
    return value


def _check_fstop(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not math.isfinite(value) or not 0.5 <= value <= 128):
        raise OptionError(f"fstop must be a number in 0.5..128, got {value!r}")
    return value


def _check_focus(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not value > 0):
        raise OptionError(f"focus must be a distance in mm > 0 (or inf), got {value!r}")
    return value


def _check_coating(value):
    if value is not None:
        from .lens.coating import coating_from_text
        if not (isinstance(value, str) and value.strip().lower() == "mixed"):
            coating_from_text(value)
    return value


def _check_texture(value):
    if value is not None and not isinstance(value, str | os.PathLike):
        raise OptionError(f"iris texture must be a file path, got {value!r}")
    return value


def _check_exposure(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not math.isfinite(value) or abs(value) > 200):
        raise OptionError(f"exposure must be a finite number, within +-200 EV, got {value!r}")
    return value


_KINDS = {int: "an integer", float: "a number"}


def _cli(check, convert=int):
    """An argparse type from a check: converts the text, then checks the value."""
    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {_KINDS.get(convert, convert.__name__)}") from None
        try:
            return check(value)
        except OptionError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return parse


def _bounces(text: str) -> tuple[int, ...]:
    return tuple(parse_int_list(text, "--bounces", allowed=lambda v: v in (2, 4),
                                accepted="2 and/or 4, each once, e.g. 2 or 2,4", unique=True))


_TABLE = [
    Option("degree", "--degree", 5, "polynomial degree of every kernel (default 5)",
           check=_checked_int("degree", 1, MAX_DEGREE)),
    Option("form", "--form", "horner", "code form: " + ", ".join(FORMS) + ", or auto (the "
           "fastest of horner and invariant per kernel structure, timed once per cache)",
           str, FORM_CHOICES),
    Option("dtype", "--dtype", "float32", "kernel precision: float32 or float64", str,
           DTYPE_CHOICES),
    Option("bounces", "--bounces", (2,), "ghost families: 2, 4 or 2,4 (default 2)", _bounces,
           check=_check_bounces),
    Option("wavelengths", "--wavelengths", 12,
           f"wavelengths over 440-660 nm (default 12, as the seed; at most {MAX_WAVELENGTHS})",
           check=_checked_int("wavelengths", 1, MAX_WAVELENGTHS)),
    Option("layout", "--layout", "baked", "kernels per (path, wavelength) ('baked') or per "
           "path with wavelength as a fifth input ('spectral')", str, LAYOUT_CHOICES),
    Option("prune", "--prune", (), "pruning pass, repeatable: budget:0.25px, budget:5um, "
           "bound:1e-3, coefficient:1e-6, parity", str, append=True, metavar="SPEC"),
    Option("refit", "--refit", False, "least-squares refit of every kernel against the exact "
           "tracer (after pruning)", None),
    Option("samples", "--samples", 400_000,
           f"splat method: aperture samples per path and wavelength (default 400000, at most "
           f"{MAX_SAMPLES})", check=_checked_int("samples", 1, MAX_SAMPLES)),
    Option("width", "--width", None, "image width in pixels (default: the sensor's)",
           check=_check_optional_size("width")),
    Option("height", "--height", None, "image height in pixels (default: the sensor's "
           "aspect)", check=_check_optional_size("height")),
    Option("blades", "--blades", 0, "iris blades (0: round; 3..64: polygonal iris)",
           check=_check_blades),
    Option("iris_rotation_deg", "--iris-rotation", 0.0, "iris rotation in degrees", float,
           check=_check_finite("iris rotation")),
    Option("ghosts_only", "--ghosts-only", False, "leave out the primary image of the light",
           None),
    Option("exact", "--exact", False, "trace every sample exactly instead of calling the "
           "kernels (slow; for validation)", None),
    Option("seed", "--seed", 0, "sampling seed", check=_checked_int("seed", 0, MAX_SEED)),
    Option("threads", "--threads", None, "worker threads (default: all cores)",
           check=_check_threads),
    Option("threshold", "--threshold", 1e-3, "source pixels emit above this fraction of the "
           "brightest", float, check=_check_threshold),
    Option("method", "--method", "auto", "ghost renderer: raster (noise-free pupil grids), "
           "splat (Monte Carlo samples) or auto (raster for point lights, splat for source "
           "images)", str, ("auto", "raster", "splat")),
    Option("layers", "--layers", 0, "also write the primary image, the N brightest ghosts "
           f"and the rest as EXR layers (0: none; at most {MAX_LAYERS})",
           check=_checked_int("layers", 0, MAX_LAYERS)),
    Option("select", "--ghosts", "all", "which ghosts: all, top:N (the N that put the most "
           "energy on the sensor, ranked by a 160 px render of the 4N (at least 64) brightest "
           "by their Fresnel estimate), min:X (at least X times the energy of the brightest) "
           "or named by their surfaces: 10,8 or '10,8 4,2'", str, check=_check_select,
           metavar="SEL"),
    Option("starburst", "--starburst", 0.0, "fraction of each point light's power in its "
           "starburst (the iris's diffraction pattern around the light's image; 0: none)",
           float, check=_check_fraction),
    Option("fstop", "--fstop", None, "stop the lens down to this f-number (default: the "
           "lens file's aperture)", float, check=_check_fstop),
    Option("focus", "--focus", None, "focus on an object this many mm in front of the lens "
           "(inf: infinity; moves the sensor to its paraxial image; default: the lens file's)",
           float, check=_check_focus),
    Option("coating", "--coating", None, "coat every surface: none, MgF2 (quarter-wave at "
           "550 nm), INDEX:WAVELENGTH (e.g. 1.38:550) or mixed (MgF2 tuned to 460-640 nm "
           "surface by surface) (default: the lens file's)", str,
           check=_check_coating),
    Option("fresnel", "--fresnel", "angle", "coating reflectance of the ghosts' reflections at "
           "each ray's angle of incidence (angle, s and p thin-film optics) or at normal "
           "incidence for every ray (normal, the seed's model)", str, ("angle", "normal")),
    Option("iris_texture", "--iris-texture", None, "PNG or EXR image of the iris's "
           "transmission (dust, scratches; luminance in [0, 1] over the square around the "
           "iris), applied to the ghosts and the starburst", str, check=_check_texture,
           metavar="FILE"),
    Option("dust", "--dust", 0, "procedural dust on the iris: this many specks (and a "
           "quarter as many scratches), seeded by --seed (0: clean)",
           check=_checked_int("dust", 0, 10000)),
    Option("per_light", "--per-light", False, "fit every kernel over the pupil for each "
           "point light (pupil polynomials or pieces per path and wavelength, built and cached "
           "per light direction; several lights render one by one; see --target-px)", None),
    Option("piecewise", "--piecewise", False, "fit every kernel against the exact tracer to "
           "--target-px: per-light kernels for point lights (each light its own), pieces over "
           "positions and directions for an image source (which may stay above the target: "
           "a warning names such paths)", None),
    Option("target_px", "--target-px", 0.1, "per-light and piecewise kernels: the error "
           "target in sensor pixels (default 0.1)", float,
           check=_check_positive("target-px")),
]
# how a render is written (``flaregen render`` and :meth:`RenderResult.save`)
_OUTPUT_TABLE = [
    Option("half", "--half", False, "write half floats (16-bit) for every layer they hold "
           "(its peak within 65504, its energy kept to 1e-3); the others stay float and are "
           "named in flaregen_float_layers", None),
    Option("compression", "--compression", "zip", "EXR compression: zip, piz, dwaa (lossy) "
           "or none", str, COMPRESSIONS),
    Option("colorspace", "--colorspace", "rec709", "EXR colour space: rec709 (linear "
           "Rec.709 / sRGB primaries, D65) or acescg (ACES AP1 primaries); the chromaticities "
           "attribute matches", str, COLORSPACE_NAMES),
    Option("exposure", "--exposure", None, "the preview's exposure in EV of the EXR's stored "
           "pixels (display value = pixel x 2^EV); default: automatic, the ghosts visible and "
           "the light blown out", float, check=_check_exposure, metavar="EV"),
]
# options of single commands (benchmarks, accuracy, reports, sequences, the cache): the
# parser keeps their defaults (``add_options(..., defaults=True)``)
_COMMAND_TABLE = [
    Option("rays", "--rays", 1 << 16, f"rays per timed batch (at most {MAX_BENCH_RAYS})",
           check=_checked_int("rays", 1, MAX_BENCH_RAYS)),
    Option("repeats", "--repeats", 7, "timed repeats, the median reported (1..100)",
           check=_checked_int("repeats", 1, 100)),
    Option("repeats_cold", "--cold-repeats", 3, "--build: cold and warm runs per scene "
           "(default 3; at most 20)", check=_checked_int("cold-repeats", 1, 20)),
    Option("bench_threads", "--threads", [1, os.cpu_count() or 1], "thread counts, e.g. "
           "1,all (default; each 1..4 x the cores)", _thread_list, check=_check_thread_list,
           dest="threads"),
    Option("bench_width", "--width", 1920, f"--render and --build: image width (default 1920; "
           f"--frames: 960; at most {MAX_SIZE})", check=_checked_int("width", 16, MAX_SIZE),
           dest="width"),
    Option("accuracy_samples", "--samples", 20000, f"landing rays per row (default 20000; "
           f"at most {MAX_LANDING})", check=_checked_int("samples", 1, MAX_LANDING),
           dest="samples"),
    Option("report_samples", "--samples", 5000, f"landing rays per measurement (default "
           f"5000; at most {MAX_LANDING})", check=_checked_int("samples", 1, MAX_LANDING),
           dest="samples"),
    Option("refit_samples", "--refit-samples", 20000, f"landing rays per refit (default "
           f"20000; at most {MAX_LANDING})", check=_checked_int("refit-samples", 1,
                                                               MAX_LANDING), metavar="N"),
    Option("accuracy_seed", "--seed", 1_000_003, f"sampling seed (0..{MAX_SEED})",
           check=_checked_int("seed", 0, MAX_SEED), dest="seed"),
    Option("wavelength", "--wavelength", 550.0, "wavelength in nm (default 550; "
           f"{WAVELENGTH_RANGE_NM[0]:g}..{WAVELENGTH_RANGE_NM[1]:g})", float,
           check=_check_wavelength),
    Option("max_pieces", "--max-pieces", 64, "at most N pieces per path (default 64; "
           "1..4096)", check=_checked_int("max-pieces", 1, 4096), metavar="N"),
    Option("workers", "--workers", 2, "worker processes (default 2; 1..256)",
           check=_checked_int("workers", 1, 256)),
    Option("frames", "--frames", 24, "frames (default 24; 1..10000)",
           check=_checked_int("frames", 1, 10000)),
    Option("sequence_repeats", "--repeats", 3, "runs of each (default 3; 1..100)",
           check=_checked_int("repeats", 1, 100), dest="repeats"),
    Option("sequence_width", "--width", 640, f"image width (default 640; 16..{MAX_SIZE})",
           check=_checked_int("width", 16, MAX_SIZE), dest="width"),
    Option("sequence_wavelengths", "--wavelengths", 12, f"wavelengths (default 12; "
           f"1..{MAX_WAVELENGTHS})", check=_checked_int("wavelengths", 1, MAX_WAVELENGTHS),
           dest="wavelengths"),
    Option("older_than", "--older-than", None, "only entries last written more than DAYS "
           "days ago (0..1e6)", float, check=_check_days, metavar="DAYS"),
]
OPTIONS: dict[str, Option] = {o.name: o for o in (*_TABLE, *_OUTPUT_TABLE, *_COMMAND_TABLE)}
OUTPUT_OPTIONS = tuple(o.name for o in _OUTPUT_TABLE)
KERNEL_OPTIONS = ("degree", "form", "dtype", "bounces", "wavelengths", "layout", "prune",
                  "refit", "focus")  # not the f-number: kernels serve every stop (kernel_lens)
RENDER_OPTIONS = (*KERNEL_OPTIONS, "fstop", "samples", "width", "height", "blades",
                  "iris_rotation_deg", "ghosts_only", "exact", "seed", "threads",
                  "threshold", "method", "layers", "select", "starburst", "coating",
                  "fresnel", "iris_texture", "dust", "per_light", "piecewise", "target_px")


def check_values(values: dict) -> dict:
    """Check option values (API or CLI) with the same limits everywhere; returns them."""
    for name, value in values.items():
        option = OPTIONS[name]
        if option.check is not None:
            option.check(value)
        elif option.choices is not None and value not in option.choices:
            raise OptionError(f"{name} must be one of {', '.join(option.choices)}, "
                              f"got {value!r}")
    return values


def add_options(parser, names: Iterable[str], defaults: bool = False) -> None:
    """Add the CLI flags of the named options (to a parser or an argument group); with
    ``defaults``, an option not given takes the table's default (else None)."""
    for name in names:
        o = OPTIONS[name]
        dest = o.dest or o.name
        if o.parse is None:
            parser.add_argument(o.flag, dest=dest, action="store_true", help=o.help)
        elif o.append:
            parser.add_argument(o.flag, dest=dest, action="append", type=o.cli_type(),
                                metavar=o.metavar, help=o.cli_help)
        else:
            parser.add_argument(o.flag, dest=dest, type=o.cli_type(), choices=o.choices,
                                default=o.default if defaults else None, metavar=o.metavar,
                                help=o.cli_help)


#: the help groups of ``flaregen render`` and the table's options in each
RENDER_GROUPS = {
    "lens and optics": ("fstop", "focus", "bounces", "select", "ghosts_only"),
    "light and scene": ("threshold",),
    "iris and coatings": ("blades", "iris_rotation_deg", "iris_texture", "dust", "coating",
                          "fresnel", "starburst"),
    "kernels and sampling": ("degree", "form", "dtype", "wavelengths", "layout", "prune",
                             "refit", "per_light", "piecewise", "target_px", "method",
                             "samples", "seed", "threads", "exact"),
    "output": ("width", "height", "layers", *OUTPUT_OPTIONS),
}


def given_options(args: argparse.Namespace, names: Iterable[str]) -> set[str]:
    """The named options the command line set (switches count when on)."""
    return {n for n in names if getattr(args, n, None) not in (None, False)}


def values_from_args(args: argparse.Namespace, names: Iterable[str],
                     defaults: dict | None = None) -> dict:
    """The named options' values from parsed CLI arguments; where not given, ``defaults``
    (e.g. a scene's) or the table's."""
    out = {}
    for name in names:
        value = getattr(args, name, None)
        if value is None or value is False:
            value = (defaults or {}).get(name, OPTIONS[name].default if value is None
                                         else value)
        if OPTIONS[name].append:
            value = tuple(value)
        out[name] = value
    return out


def kernel_passes(prune: Iterable[str], refit: bool) -> list[str]:
    """The pass specs of ``--prune`` options followed by ``refit`` if asked for."""
    return [*prune, *(["refit"] if refit else [])]
