"""Parsing of option values shared by the CLI and the API: number lists, ghost selections."""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["parse_float_list", "parse_ghost_selection", "parse_int_list", "unit_fraction"]


def unit_fraction(text: str) -> float:
    """An argparse type: a number in (0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"{value} must lie in (0, 1]")
    return value


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def parse_int_list(text: str, option: str, allowed: Callable[[int], bool] = lambda v: True,
                   accepted: str = "integers", unique: bool = False) -> list[int]:
    """``"2,4"`` -> ``[2, 4]`` (with ``unique``, no value twice); raises
    ``argparse.ArgumentTypeError`` naming the option."""
    try:
        values = [int(t) for t in _split(text)]
    except ValueError:
        message = f"{option}: {text!r} is not a list of {accepted}"
        raise argparse.ArgumentTypeError(message) from None
    if not values or not all(allowed(v) for v in values) or (
            unique and len(set(values)) != len(values)):
        raise argparse.ArgumentTypeError(f"{option}: {text!r}; accepted: {accepted}")
    return values


def parse_float_list(text: str, option: str, count: int | None = None) -> list[float]:
    """``"1.5,-2"`` -> ``[1.5, -2.0]`` (optionally exactly ``count`` values)."""
    try:
        values = [float(t) for t in _split(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{option}: {text!r} is not a list of numbers") from None
    if count is not None and len(values) != count:
        raise argparse.ArgumentTypeError(f"{option}: expected {count} numbers, got {text!r}")
    return values


def parse_ghost_selection(tokens: list[str], lens, default_bounces: int = 2) -> list:
    """Ghost selection words: ``primary``, ``all`` (primary + every 2-bounce ghost),
    ``bounces:N`` (every N-bounce ghost), ``top:N`` / ``min:X`` (the brightest 2-bounce
    ghosts, see :func:`flaregen.kernels.select_ghosts`) or a reflection list such as ``2,0``.

    Returns a list of reflection tuples, ``None`` standing for the primary path; the paths
    come from :func:`flaregen.kernels.lens_paths`, the one place they are enumerated.
    """
    from .errors import OptionError
    from .kernels import lens_paths

    out: list = []
    for token in tokens or ["all"]:
        word = token.strip().lower()
        if word == "primary":
            out.append(None)
        elif word == "all":
            out.extend(lens_paths(lens, True, (default_bounces,)))
        elif word.startswith("bounces:"):
            try:
                bounces = int(word.split(":", 1)[1])
            except ValueError:
                raise OptionError(f"ghost selection {token!r}: expected bounces:N") from None
            out.extend(lens_paths(lens, False, (bounces,)))
        elif word.startswith(("top:", "min:")):
            out.extend(lens_paths(lens, False, (default_bounces,), select=word))
        else:
            try:
                refl = tuple(int(v) for v in word.strip("()").split(","))
            except ValueError:
                raise OptionError(f"ghost selection {token!r}: accepted are 'primary', 'all', "
                                  "'bounces:N', 'top:N', 'min:X' or surface indices such as "
                                  "2,0") from None
            out.extend(lens_paths(lens, False, ghosts=[refl]))
    unique = []
    for item in out:
        if item not in unique:
            unique.append(item)
    return unique
