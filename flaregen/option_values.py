"""Parsers and checks of option values, for the option table (:mod:`flaregen.settings`).

A parser turns command-line text into a value and raises ``argparse.ArgumentTypeError``
naming the flag and what it accepts; a check bounds a value (from the CLI or the API) and
raises :class:`~flaregen.errors.OptionError`. :func:`cli` joins a check to a parser.
"""

from __future__ import annotations

import argparse
import math
import os

from .codegen.forms import FORMS
from .errors import OptionError
from .lens.glass import WAVELENGTH_RANGE_NM
from .options import parse_float_list, parse_int_list
from .poly.transfer import MAX_DEGREE
from .render.plan_schema import check_blades

__all__ = ["angles", "bounce_list", "bounces", "check_blades", "check_bounces", "check_coating",
           "check_days", "check_exposure", "check_finite", "check_focus", "check_fraction",
           "check_fstop", "check_optional_size", "check_positive", "check_select",
           "check_texture", "check_thread_list", "check_threads", "check_threshold",
           "check_wavelength", "checked_int", "cli", "colour", "degree_list", "form_list",
           "ghost_path", "light", "light_pixel", "thread_list"]


def checked_int(name: str, lo: int, hi: int, accept: str | None = None):
    """A check: an integer in lo..hi (``accept`` describes it in the message)."""
    def check(value):
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise OptionError(f"{name} must be {accept or f'an integer in {lo}..{hi}'}, "
                              f"got {value!r}")
        return value
    return check


def check_finite(name: str):
    def check(value):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            raise OptionError(f"{name} must be a finite number, got {value!r}")
        return value
    return check


def check_positive(name: str):
    finite = check_finite(name)

    def check(value):
        if finite(value) <= 0:
            raise OptionError(f"{name} must be a positive number, got {value!r}")
        return value
    return check


def check_threshold(value):
    if not isinstance(value, int | float) or not 0.0 <= value < 1.0:
        raise OptionError(f"threshold must lie in [0, 1), got {value!r}")
    return value


def check_bounces(value):
    if not value or not set(value) <= {2, 4} or len(set(value)) != len(value):
        raise OptionError(f"bounces must be 2 and/or 4, each once, got {value!r}")
    return tuple(value)


def check_threads(value):
    if value is None:
        return value
    cores = os.cpu_count() or 1
    return checked_int("threads", 1, 4 * cores)(value)


def check_thread_list(value):
    if not isinstance(value, list | tuple) or not value:
        raise OptionError(f"threads must be a list of thread counts, got {value!r}")
    for count in value:
        check_threads(count)
    return value


def thread_list(text: str) -> list[int]:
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


def check_wavelength(value):
    lo, hi = WAVELENGTH_RANGE_NM
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise OptionError(f"wavelength must be a number of nm in {lo:g}..{hi:g}, got {value!r}")
    return value


def check_days(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not 0 <= value <= 1e6):
        raise OptionError(f"older-than must be a number of days in 0..1e6, got {value!r}")
    return value


def check_optional_size(name: str):
    inner = checked_int(name, 1, 16384)

    def check(value):
        return value if value is None else inner(value)
    return check


def check_select(value):
    from .kernels import selection

    if not isinstance(value, str):
        raise OptionError(f"ghost selection must be text such as top:50, got {value!r}")
    selection(value)  # the grammar only
    return value


def check_fraction(value):
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
        raise OptionError(f"starburst must be a number in [0, 1], got {value!r}")
    return value


def check_fstop(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not math.isfinite(value) or not 0.5 <= value <= 128):
        raise OptionError(f"fstop must be a number in 0.5..128, got {value!r}")
    return value


def check_focus(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not value > 0):
        raise OptionError(f"focus must be a distance in mm > 0 (or inf), got {value!r}")
    return value


def check_coating(value):
    if value is not None:
        from .lens.coating import coating_from_text
        if not (isinstance(value, str) and value.strip().lower() == "mixed"):
            coating_from_text(value)
    return value


def check_texture(value):
    if value is not None and not isinstance(value, str | os.PathLike):
        raise OptionError(f"iris texture must be a file path, got {value!r}")
    return value


def check_exposure(value):
    if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                              or not math.isfinite(value) or abs(value) > 200):
        raise OptionError(f"exposure must be a finite number, within +-200 EV, got {value!r}")
    return value


_KINDS = {int: "an integer", float: "a number"}


def cli(check, convert=int):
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


def bounces(text: str) -> tuple[int, ...]:
    return tuple(parse_int_list(text, "--bounces", allowed=lambda v: v in (2, 4),
                                accepted="2 and/or 4, each once, e.g. 2 or 2,4", unique=True))


def degree_list(text: str) -> list[int]:
    """``--degree 3,5,7`` of the commands that measure several degrees."""
    return parse_int_list(text, "--degree", allowed=lambda v: 1 <= v <= MAX_DEGREE,
                          accepted=f"degrees 1..{MAX_DEGREE}, e.g. 3,5,7")


def bounce_list(text: str) -> list[int]:
    """``--bounces`` of a ghost ranking: 2, 4 or 6 reflections, each once."""
    return parse_int_list(text, "--bounces", allowed=lambda v: v in (2, 4, 6),
                          accepted="2, 4 or 6, each once, e.g. 2 or 2,4", unique=True)


def form_list(text: str) -> list[str]:
    """``--forms horner,table``: code forms, comma separated."""
    forms = [f.strip() for f in text.split(",") if f.strip()]
    if not forms or any(f not in FORMS for f in forms):
        raise argparse.ArgumentTypeError(f"--forms: {text!r}; accepted: {', '.join(FORMS)}")
    return forms


def ghost_path(text: str) -> tuple[int, ...]:
    """``--ghost 2,0``: one ghost by its surface indices."""
    return tuple(parse_int_list(text, "--ghost", accepted="surface indices, e.g. 2,0"))


def _numbers(text: str, flag: str, counts: tuple[int, ...], form: str) -> list[float]:
    values = parse_float_list(text, flag)
    if len(values) not in counts:
        raise argparse.ArgumentTypeError(f"{flag}: expected {form}, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{flag}: values must be finite, got {text!r}")
    return values


def light(text: str):
    """``--light TX,TY[,I]``: a :class:`~flaregen.render.PointLight`."""
    from .render import PointLight

    return PointLight(*_numbers(text, "--light", (2, 3), "THETA_X,THETA_Y[,INTENSITY] in "
                                "degrees"))


def light_pixel(text: str) -> tuple[float, ...]:
    """``--light-px X,Y[,I]``: where a light's image lands, in pixels."""
    return tuple(_numbers(text, "--light-px", (2, 3), "X,Y[,INTENSITY] in pixels"))


def colour(text: str) -> tuple[float, float, float]:
    """``--colour R,G,B``: a linear Rec.709 colour, not black."""
    values = _numbers(text, "--colour", (3,), "R,G,B (linear Rec.709)")
    if min(values) < 0 or max(values) <= 0:
        raise argparse.ArgumentTypeError(f"--colour: R,G,B must be >= 0 and not all 0, got "
                                         f"{text!r}")
    return tuple(values)


def angles(text: str) -> tuple[float, float]:
    """``--fit-light TX,TY``: the field angles (degrees) of the light kernels are fitted to."""
    values = parse_float_list(text, "--fit-light", count=2)
    if not all(math.isfinite(v) and abs(v) < 90.0 for v in values):
        raise argparse.ArgumentTypeError(f"--fit-light: field angles must be finite and within "
                                         f"(-90, 90) deg, got {text!r}")
    return values[0], values[1]
