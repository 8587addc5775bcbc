"""The one table of user options (name, type, default, help), shared by the CLI and the API.

:data:`OPTIONS` lists every option of kernel generation and rendering once. The API's
:class:`~flaregen.render.RenderSettings` takes its defaults from it; the CLI adds argparse
flags from it (:func:`add_options`) and reads them back (:func:`values_from_args`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from .codegen.forms import FORMS
from .codegen.printer import CTYPES
from .kernels import LAYOUTS
from .options import parse_int_list
from .options import positive_int as _positive

__all__ = ["KERNEL_OPTIONS", "OPTIONS", "RENDER_OPTIONS", "Option", "add_options",
           "kernel_passes", "values_from_args"]

FORM_CHOICES = tuple(FORMS)
DTYPE_CHOICES = tuple(CTYPES)
LAYOUT_CHOICES = LAYOUTS


@dataclass(frozen=True)
class Option:
    """One option: API keyword ``name``, CLI ``flag``, ``default``, ``help``; ``parse`` turns
    the CLI text into the value (None: a boolean switch; ``append``: repeatable)."""

    name: str
    flag: str
    default: object
    help: str
    parse: Callable[[str], object] | None = str
    choices: tuple[str, ...] | None = None
    append: bool = False
    metavar: str | None = None


def _bounces(text: str) -> tuple[int, ...]:
    return tuple(parse_int_list(text, "--bounces", allowed=lambda v: v in (2, 4),
                                accepted="2 and/or 4, e.g. 2 or 2,4"))


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"{value} must be >= 0")
    return value


_TABLE = [
    Option("degree", "--degree", 3, "polynomial degree of every kernel (default 3)", _positive),
    Option("form", "--form", "horner", "code form: naive, table, shared or horner",
           str, FORM_CHOICES),
    Option("dtype", "--dtype", "float32", "kernel precision: float32 or float64", str,
           DTYPE_CHOICES),
    Option("bounces", "--bounces", (2,), "ghost families: 2, 4 or 2,4 (default 2)", _bounces),
    Option("wavelengths", "--wavelengths", 12,
           "wavelengths over 440-660 nm (default 12, as the seed)", _positive),
    Option("layout", "--layout", "baked", "kernels per (path, wavelength) ('baked') or per "
           "path with wavelength as a fifth input ('spectral')", str, LAYOUT_CHOICES),
    Option("prune", "--prune", (), "pruning pass, repeatable: budget:0.25px, budget:5um, "
           "bound:1e-3, coefficient:1e-6, parity", str, append=True, metavar="SPEC"),
    Option("refit", "--refit", False, "least-squares refit of every kernel against the exact "
           "tracer (after pruning)", None),
    Option("samples", "--samples", 400_000,
           "aperture samples per path and wavelength (default 400000)", _positive),
    Option("width", "--width", None, "image width in pixels (default: the sensor's)",
           _positive),
    Option("height", "--height", None, "image height in pixels (default: the sensor's "
           "aspect)", _positive),
    Option("blades", "--blades", 0, "iris blades (0: round; 3..64: polygonal iris)", int),
    Option("iris_rotation_deg", "--iris-rotation", 0.0, "iris rotation in degrees", float),
    Option("ghosts_only", "--ghosts-only", False, "leave out the primary image of the light",
           None),
    Option("exact", "--exact", False, "trace every sample exactly instead of calling the "
           "kernels (slow; for validation)", None),
    Option("seed", "--seed", 0, "sampling seed", int),
    Option("threads", "--threads", None, "worker threads (default: all cores)", _positive),
    Option("threshold", "--threshold", 1e-3, "source pixels emit above this fraction of the "
           "brightest", _nonnegative_float),
]
OPTIONS: dict[str, Option] = {o.name: o for o in _TABLE}
KERNEL_OPTIONS = ("degree", "form", "dtype", "bounces", "wavelengths", "layout", "prune",
                  "refit")
RENDER_OPTIONS = (*KERNEL_OPTIONS, "samples", "width", "height", "blades", "iris_rotation_deg",
                  "ghosts_only", "exact", "seed", "threads", "threshold")


def add_options(parser: argparse.ArgumentParser, names: Iterable[str]) -> None:
    """Add the CLI flags of the named options."""
    for name in names:
        o = OPTIONS[name]
        if o.parse is None:
            parser.add_argument(o.flag, dest=o.name, action="store_true", help=o.help)
        elif o.append:
            parser.add_argument(o.flag, dest=o.name, action="append", type=o.parse,
                                metavar=o.metavar, help=o.help)
        else:
            parser.add_argument(o.flag, dest=o.name, type=o.parse, choices=o.choices,
                                default=o.default, metavar=o.metavar, help=o.help)


def values_from_args(args: argparse.Namespace, names: Iterable[str]) -> dict:
    """The named options' values from parsed CLI arguments (defaults where not given)."""
    out = {}
    for name in names:
        value = getattr(args, name, None)
        if value is None:
            value = OPTIONS[name].default
        if OPTIONS[name].append:
            value = tuple(value)
        out[name] = value
    return out


def kernel_passes(prune: Iterable[str], refit: bool) -> list[str]:
    """The pass specs of ``--prune`` options followed by ``refit`` if asked for."""
    return [*prune, *(["refit"] if refit else [])]
