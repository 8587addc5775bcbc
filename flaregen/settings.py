"""The one table of user options (name, type, default, help), shared by the CLI and the API.

:data:`OPTIONS` lists every option of kernel generation and rendering once, and every other
flag of every command. The API's :class:`~flaregen.render.RenderSettings` takes its defaults
from it; the CLI adds argparse flags from it (:func:`add_options`: the commands add no flag
of their own) and reads them back (:func:`values_from_args`). The values' parsers and checks
are in :mod:`flaregen.option_values`.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from . import option_values as ov
from .codegen.forms import FORMS
from .codegen.printer import CTYPES
from .errors import OptionError
from .kernels import LAYOUTS
from .lens.glass import WAVELENGTH_RANGE_NM
from .options import unit_fraction
from .poly.transfer import MAX_DEGREE
from .render.plan_schema import BLADES

__all__ = ["COLORSPACE_NAMES", "COMPRESSIONS", "KERNEL_OPTIONS", "LENS_HELP", "MAX_SAMPLES",
           "OPTIONS", "OUTPUT_OPTIONS", "RENDER_GROUPS", "RENDER_OPTIONS", "Option",
           "add_options", "check_values", "given_options", "kernel_passes",
           "values_from_args"]

FORM_CHOICES = (*FORMS, "auto")  # auto: measured per kernel structure (build.autoform)
COMPRESSIONS = ("zip", "piz", "dwaa", "none")  # EXR compressions (render.images)
COLORSPACE_NAMES = ("rec709", "acescg")         # output colour spaces (render.colorspace)
DTYPE_CHOICES = tuple(CTYPES)
LENS_HELP = "bundled lens name, .toml / .fx / .zmx file or DATABASE.json#NAME"
LAYOUT_CHOICES = LAYOUTS


@dataclass(frozen=True)
class Option:
    """One option: API keyword ``name``, CLI ``flag``, ``default``, ``help``; ``parse`` turns
    the CLI text into the value (None: a boolean switch; ``append``: repeatable; ``nargs``
    '+': one or more words, '?': the value may be left out, ``const`` then); ``check``
    bounds the value (the same limits for the CLI and the API).

    A flag means one thing in every command. Where commands differ in its default, range or
    in taking a list, each variant is its own entry with the same flag and ``dest`` and
    names the entry it varies in ``of``."""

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
    nargs: str | None = None
    const: object = None
    aliases: tuple[str, ...] = ()  # further spellings of the flag
    required: bool = False
    of: str | None = None  # the entry this one is a variant of (same flag, same meaning)

    @property
    def cli_help(self) -> str:
        """The help text, with the default where the text does not state it."""
        if self.parse is None or self.required or "default" in self.help:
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
        return ov.cli(self.check, self.parse)


MAX_SAMPLES = 1_000_000_000
MAX_WAVELENGTHS = 64
MAX_LAYERS = 64
MAX_SEED = 2**63 - 1
MAX_LANDING = 1_000_000  # landing rays of one accuracy measurement or refit
MAX_BENCH_RAYS = 1 << 24
MAX_SIZE = 16384  # image width or height in pixels


_TABLE = [
    Option("degree", "--degree", 5, "polynomial degree of every kernel (default 5)",
           check=ov.checked_int("degree", 1, MAX_DEGREE)),
    Option("form", "--form", "horner", "code form: " + ", ".join(FORMS) + ", or auto (the "
           "fastest of horner and invariant per kernel structure, timed once per cache)",
           str, FORM_CHOICES),
    Option("dtype", "--dtype", "float32", "kernel precision: float32 or float64", str,
           DTYPE_CHOICES),
    Option("bounces", "--bounces", (2,), "ghost families: 2, 4 or 2,4 (default 2)", ov.bounces,
           check=ov.check_bounces),
    Option("wavelengths", "--wavelengths", 12,
           f"wavelengths over 440-660 nm (default 12, as the seed; at most {MAX_WAVELENGTHS})",
           check=ov.checked_int("wavelengths", 1, MAX_WAVELENGTHS)),
    Option("layout", "--layout", "baked", "kernels per (path, wavelength) ('baked') or per "
           "path with wavelength as a fifth input ('spectral')", str, LAYOUT_CHOICES),
    Option("prune", "--prune", (), "pruning pass, repeatable: budget:0.25px, budget:5um, "
           "bound:1e-3, coefficient:1e-6, parity", str, append=True, metavar="SPEC"),
    Option("refit", "--refit", False, "least-squares refit of every kernel against the exact "
           "tracer (after pruning)", None),
    Option("samples", "--samples", 400_000,
           f"splat method: aperture samples per path and wavelength (default 400000, at most "
           f"{MAX_SAMPLES})", check=ov.checked_int("samples", 1, MAX_SAMPLES)),
    Option("width", "--width", None, "image width in pixels (default: the sensor's)",
           check=ov.check_optional_size("width")),
    Option("height", "--height", None, "image height in pixels (default: the sensor's "
           "aspect)", check=ov.check_optional_size("height")),
    Option("blades", "--blades", 0, f"iris blades: {BLADES} (a polygonal iris)",
           check=ov.check_blades),
    Option("iris_rotation_deg", "--iris-rotation", 0.0, "iris rotation in degrees", float,
           check=ov.check_finite("iris rotation")),
    Option("ghosts_only", "--ghosts-only", False, "leave out the primary image of the light",
           None),
    Option("exact", "--exact", False, "trace every sample exactly instead of calling the "
           "kernels (slow; for validation)", None),
    Option("seed", "--seed", 0, "sampling seed", check=ov.checked_int("seed", 0, MAX_SEED)),
    Option("threads", "--threads", None, "worker threads (default: all cores)",
           check=ov.check_threads),
    Option("threshold", "--threshold", 1e-3, "source pixels emit above this fraction of the "
           "brightest", float, check=ov.check_threshold),
    Option("method", "--method", "auto", "ghost renderer: raster (noise-free pupil grids), "
           "splat (Monte Carlo samples) or auto (raster for point lights, splat for source "
           "images)", str, ("auto", "raster", "splat")),
    Option("layers", "--layers", 0, "also write the primary image, the N brightest ghosts "
           f"and the rest as EXR layers (0: none; at most {MAX_LAYERS})",
           check=ov.checked_int("layers", 0, MAX_LAYERS)),
    Option("select", "--ghosts", "all", "which ghosts: all, top:N (the N that put the most "
           "energy on the sensor, ranked by a 160 px render of the 4N (at least 64) brightest "
           "by their Fresnel estimate), min:X (at least X times the energy of the brightest) "
           "or named by their surfaces: 10,8 or '10,8 4,2'", str, check=ov.check_select,
           metavar="SEL"),
    Option("starburst", "--starburst", 0.0, "fraction of each point light's power in its "
           "starburst (the iris's diffraction pattern around the light's image; 0: none)",
           float, check=ov.check_fraction),
    Option("fstop", "--fstop", None, "stop the lens down to this f-number (default: the "
           "lens file's aperture)", float, check=ov.check_fstop),
    Option("focus", "--focus", None, "focus on an object this many mm in front of the lens "
           "(inf: infinity; moves the sensor to its paraxial image; default: the lens file's)",
           float, check=ov.check_focus),
    Option("coating", "--coating", None, "coat every surface: none, MgF2 (quarter-wave at "
           "550 nm), INDEX:WAVELENGTH (e.g. 1.38:550) or mixed (MgF2 tuned to 460-640 nm "
           "surface by surface) (default: the lens file's)", str,
           check=ov.check_coating),
    Option("fresnel", "--fresnel", "angle", "coating reflectance of the ghosts' reflections at "
           "each ray's angle of incidence (angle, s and p thin-film optics) or at normal "
           "incidence for every ray (normal, the seed's model)", str, ("angle", "normal")),
    Option("iris_texture", "--iris-texture", None, "PNG or EXR image of the iris's "
           "transmission (dust, scratches; luminance in [0, 1] over the square around the "
           "iris), applied to the ghosts and the starburst", str, check=ov.check_texture,
           metavar="FILE"),
    Option("dust", "--dust", 0, "procedural dust on the iris: this many specks (and a "
           "quarter as many scratches), seeded by --seed (0: clean)",
           check=ov.checked_int("dust", 0, 10000)),
    Option("per_light", "--per-light", False, "fit every kernel over the pupil for each "
           "point light (pupil polynomials or pieces per path and wavelength, built and cached "
           "per light direction; several lights render one by one; see --target-px)", None),
    Option("piecewise", "--piecewise", False, "fit every kernel against the exact tracer to "
           "--target-px: per-light kernels for point lights (each light its own), pieces over "
           "positions and directions for an image source (which may stay above the target: "
           "a warning names such paths)", None),
    Option("target_px", "--target-px", 0.1, "per-light and piecewise kernels: the error "
           "target in sensor pixels (default 0.1)", float,
           check=ov.check_positive("target-px")),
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
           "the light blown out", float, check=ov.check_exposure, metavar="EV"),
]
# options of single commands (benchmarks, accuracy, reports, sequences, the cache): the
# parser keeps their defaults (``add_options(..., defaults=True)``)
_COMMAND_TABLE = [
    Option("rays", "--rays", 1 << 16, f"rays per timed batch (at most {MAX_BENCH_RAYS})",
           check=ov.checked_int("rays", 1, MAX_BENCH_RAYS)),
    Option("repeats", "--repeats", 7, "timed repeats, the median reported (1..100)",
           check=ov.checked_int("repeats", 1, 100)),
    Option("repeats_cold", "--cold-repeats", 3, "--build: cold and warm runs per scene "
           "(default 3; at most 20)", check=ov.checked_int("cold-repeats", 1, 20)),
    Option("bench_threads", "--threads", [1, os.cpu_count() or 1], "thread counts, e.g. "
           "1,all (default; each 1..4 x the cores)", ov.thread_list, check=ov.check_thread_list,
           dest="threads", of="threads"),
    Option("bench_width", "--width", 1920, f"--render and --build: image width (default 1920; "
           f"--frames: 960; at most {MAX_SIZE})", check=ov.checked_int("width", 16, MAX_SIZE),
           dest="width", of="width"),
    Option("accuracy_samples", "--samples", 20000, f"landing rays per row (default 20000; "
           f"at most {MAX_LANDING})", check=ov.checked_int("samples", 1, MAX_LANDING),
           dest="samples", of="samples"),
    Option("report_samples", "--samples", 5000, f"landing rays per measurement (default "
           f"5000; at most {MAX_LANDING})", check=ov.checked_int("samples", 1, MAX_LANDING),
           dest="samples", of="samples"),
    Option("refit_samples", "--refit-samples", 20000, f"landing rays per refit (default "
           f"20000; at most {MAX_LANDING})", check=ov.checked_int("refit-samples", 1,
                                                               MAX_LANDING), metavar="N"),
    Option("accuracy_seed", "--seed", 1_000_003, f"sampling seed (0..{MAX_SEED})",
           check=ov.checked_int("seed", 0, MAX_SEED), dest="seed", of="seed"),
    Option("wavelength", "--wavelength", 550.0, "wavelength in nm (default 550; "
           f"{WAVELENGTH_RANGE_NM[0]:g}..{WAVELENGTH_RANGE_NM[1]:g})", float,
           check=ov.check_wavelength),
    Option("max_pieces", "--max-pieces", 64, "at most N pieces per path (default 64; "
           "1..4096)", check=ov.checked_int("max-pieces", 1, 4096), metavar="N"),
    Option("workers", "--workers", 2, "worker processes (default 2; 1..256)",
           check=ov.checked_int("workers", 1, 256)),
    Option("frames", "--frames", 24, "frames (default 24; 1..10000)",
           check=ov.checked_int("frames", 1, 10000)),
    Option("sequence_repeats", "--repeats", 3, "runs of each (default 3; 1..100)",
           check=ov.checked_int("repeats", 1, 100), dest="repeats", of="repeats"),
    Option("sequence_width", "--width", 640, f"image width (default 640; 16..{MAX_SIZE})",
           check=ov.checked_int("width", 16, MAX_SIZE), dest="width", of="width"),
    Option("sequence_wavelengths", "--wavelengths", 12, f"wavelengths (default 12; "
           f"1..{MAX_WAVELENGTHS})", check=ov.checked_int("wavelengths", 1, MAX_WAVELENGTHS),
           dest="wavelengths", of="wavelengths"),
    Option("older_than", "--older-than", None, "only entries last used more than DAYS "
           "days ago (0..1e6)", float, check=ov.check_days, metavar="DAYS"),
    Option("degrees", "--degree", [1, 3, 5, 7], "polynomial degrees, comma separated",
           ov.degree_list, dest="degree", of="degree"),
    Option("bench_degrees", "--degree", [3, 5, 7], "degrees", ov.degree_list, dest="degree",
           of="degree"),
    Option("report_degrees", "--degree", [3, 5], "degrees", ov.degree_list, dest="degree",
           of="degree"),
    Option("paths", "--ghosts", ["all"], "paths: 'all' (primary and every 2-bounce ghost, the "
           "default), 'primary', 'bounces:4', or reflections such as 2,0", str, nargs="+",
           metavar="SEL", dest="select", of="select"),
    Option("rank_bounces", "--bounces", [2], "numbers of reflections, comma separated "
           "(default: 2)", ov.bounce_list, dest="bounces", of="bounces"),
    Option("fit_light", "--fit-light", None, "kernels fitted over the pupil only, to one point "
           "light at these field angles (deg): pupil polynomials or pieces per path and "
           "wavelength", ov.angles, metavar="TX,TY"),
    Option("pieces", "--piecewise", False, "kernels fitted over positions and directions: "
           "adaptive pieces per path (a warning names paths that stay above --target-px)",
           None, dest="piecewise", of="piecewise"),
    Option("error_map", "--map", False, "show where each fit's error sits", None, dest="map"),
    Option("forms", "--forms", list(FORMS), "forms", ov.form_list),
    Option("ghost", "--ghost", None, "ghost to time, e.g. 2,0 (default: the brightest 2-bounce "
           "ghost)", ov.ghost_path),
    Option("no_sweep", "--no-sweep", False, "skip the pruning sweep", None),
    Option("no_dense", "--no-dense", False, "skip the dense reference system", None),
    Option("bench_render", "--render", False, "instead: the default scene rendered by the "
           "raster and the splat method, times at equal noise", None, dest="render"),
    Option("bench_frames", "--frames", None, "instead: N frames (default 24) of a moving light "
           "in one session, default scene at --width (default 960), ms per frame and its split",
           nargs="?", const=24, metavar="N", dest="frames", of="frames",
           check=ov.checked_int("frames", 1, 1000, "a frame count in 1..1000")),
    Option("bench_build", "--build", False, "instead: cold and warm renders of four scenes, "
           "each a new process, with the compilers' CPU-seconds", None, dest="build"),
    Option("keep", "--keep", 0.6, "pruning target: this fraction of the terms (default: 0.6)",
           unit_fraction),
    Option("columns", "--columns", 6, "tiles per row (default: 6)",
           check=ov.checked_int("columns", 1, 64)),
    Option("sort", "--sort", False, "rank by the energy each ghost puts on the sensor (a 160 px "
           "render of every ghost), brightest first, with its surfaces and share of the ghost "
           "energy", None),
    Option("cold", "--cold", False, "start from an empty build cache (the first run builds "
           "everything)", None),
]
# what commands read and write (lens, lights, files, progress, servers): as the commands above
_CLI_TABLE = [
    Option("lens", "--lens", None, LENS_HELP + " (default: the default scene's double Gauss)",
           str),
    Option("lenient", "--lenient", False, "clamp small inconsistencies of the lens file (with a "
           "warning) instead of refusing it", None),
    Option("source", "--source", None, "an HDR plate (.exr) whose bright pixels emit; the "
           "frame takes its aspect (default: the scene's light)", str),
    Option("light", "--light", None, "a point light at field angles (degrees) with intensity I "
           "(default 1); repeatable; replaces --source (default: the scene's light, 5,2.5)",
           ov.light, append=True, metavar="TX,TY[,I]"),
    Option("light_px", "--light-px", None, "a point light whose image lands at pixel column X, "
           "row Y of the rendered frame ((0, 0): the top-left pixel's centre; outside the frame "
           "allowed, within the lens's field); repeatable (default: none)", ov.light_pixel,
           append=True, metavar="X,Y[,I]"),
    Option("colour", "--colour", None, "the lights' linear Rec.709 colour: one for every light, "
           "or one per light in the order given (--light first, then --light-px) (default: "
           "1,1,1)", ov.colour, append=True, metavar="R,G,B", aliases=("--color",)),
    Option("out", "--out", "flare.exr", "output EXR", str),
    Option("generate_out", "--out", "generated", "output folder", str, dest="out", of="out"),
    Option("convert_out", "--out", None, "the .toml file to write", str, aliases=("-o",),
           required=True, dest="out", of="out"),
    Option("png", "--png", None, "preview PNG (default: the EXR's name with .png)", str),
    Option("sheet_png", "--png", "ghosts.png", "the contact sheet", str, dest="png", of="png"),
    Option("coating_png", "--png", None, "coating: write the side-by-side images here", str,
           dest="png", of="png"),
    Option("diff", "--diff", "difference.exr", "difference image to write", str),
    Option("json", "--json", None, "also write the results as JSON, stamped with the machine "
           "and the date", str),
    Option("plot", "--plot", None, "write a plot (needs matplotlib)", str),
    Option("quiet", "--quiet", False, "no progress display", None),
    Option("cache", "--cache", None, "cache folder (default: FLAREGEN_CACHE or "
           "~/.cache/flaregen)", str),
    Option("db", "--db", None, "list the lenses of a patent lens database (JSON) instead", str,
           metavar="FILE.json"),
    Option("scheduler", "--scheduler", None, "address of a running Dask scheduler, e.g. "
           "tcp://10.0.0.5:8786 (default: start a local cluster)", str, metavar="ADDRESS"),
    Option("modules", "--modules", "ship", "ship: send the kernel modules built here to the "
           "workers (default); cache: workers use their build cache (FLAREGEN_CACHE shared "
           "with this machine)", str, ("ship", "cache")),
    Option("force", "--force", False, "render frames already done too", None),
    Option("port", "--port", 8765, "port on 127.0.0.1 (default 8765; 0: any free port)",
           check=ov.checked_int("port", 0, 65535)),
]
OPTIONS: dict[str, Option] = {o.name: o for o in (*_TABLE, *_OUTPUT_TABLE, *_COMMAND_TABLE,
                                                  *_CLI_TABLE)}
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
    ``defaults``, an option not given takes the table's default (else None). Each argparse
    action keeps its entry as ``table_option``."""
    for name in names:
        o = OPTIONS[name]
        flags = (o.flag, *o.aliases)
        common = {"dest": o.dest or o.name}
        if o.required:
            common["required"] = True
        if o.parse is None:
            action = parser.add_argument(*flags, action="store_true", help=o.help, **common)
        elif o.append:
            action = parser.add_argument(*flags, action="append", type=o.cli_type(),
                                         metavar=o.metavar, help=o.cli_help, **common)
        else:
            extra = {"nargs": o.nargs} if o.nargs else {}
            if o.nargs == "?":
                extra["const"] = o.const
            action = parser.add_argument(*flags, type=o.cli_type(), choices=o.choices,
                                         default=o.default if defaults else None,
                                         metavar=o.metavar, help=o.cli_help, **extra,
                                         **common)
        action.table_option = o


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
