"""Lights on the command line: by field angle (``--light``), by where their image lands in
the frame (``--light-px``), and their colour (``--colour``)."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

from ..errors import OptionError
from ..options import parse_float_list
from ..render import PointLight

__all__ = ["add_light_arguments", "lights_from_args"]


def _numbers(text: str, flag: str, counts: tuple[int, ...], form: str) -> list[float]:
    values = parse_float_list(text, flag)
    if len(values) not in counts:
        raise argparse.ArgumentTypeError(f"{flag}: expected {form}, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{flag}: values must be finite, got {text!r}")
    return values


def _light(text: str) -> PointLight:
    return PointLight(*_numbers(text, "--light", (2, 3), "THETA_X,THETA_Y[,INTENSITY] in "
                                "degrees"))


def _pixel(text: str) -> tuple[float, ...]:
    return tuple(_numbers(text, "--light-px", (2, 3), "X,Y[,INTENSITY] in pixels"))


def _colour(text: str) -> tuple[float, float, float]:
    values = _numbers(text, "--colour", (3,), "R,G,B (linear Rec.709)")
    if min(values) < 0 or max(values) <= 0:
        raise argparse.ArgumentTypeError(f"--colour: R,G,B must be >= 0 and not all 0, got "
                                         f"{text!r}")
    return tuple(values)


def add_light_arguments(group) -> None:
    """``--light``, ``--light-px`` and ``--colour`` on a parser or argument group."""
    group.add_argument("--light", action="append", type=_light, metavar="TX,TY[,I]",
                       help="a point light at field angles (degrees) with intensity I "
                            "(default 1); repeatable; replaces --source (default: the "
                            "scene's light, 5,2.5)")
    group.add_argument("--light-px", action="append", type=_pixel, metavar="X,Y[,I]",
                       help="a point light whose image lands at pixel column X, row Y of "
                            "the rendered frame ((0, 0): the top-left pixel's centre; "
                            "outside the frame allowed, within the lens's field); repeatable "
                            "(default: none)")
    group.add_argument("--colour", "--color", action="append", type=_colour, dest="colour",
                       metavar="R,G,B", help="the lights' linear Rec.709 colour: one for "
                       "every light, or one per light in the order given (--light first, "
                       "then --light-px) (default: 1,1,1)")


def lights_from_args(args, lens, values: dict, lenient: bool = False) -> list | None:
    """The lights the arguments give (None: none given), with pixel positions resolved on
    ``lens`` as the render sees it (``values``: fstop, focus, width, height)."""
    lights = list(args.light or [])
    if args.light_px:
        from ..lens import load_lens
        from ..lens.adjust import adjusted
        from ..render.scene import light_at_pixel

        seen = adjusted(load_lens(lens, lenient=lenient), values.get("fstop"),
                        values.get("focus"))
        lights += [light_at_pixel(seen, x, y, values.get("width"), values.get("height"),
                                  *rest) for x, y, *rest in args.light_px]
    colours = args.colour or []
    if colours and not lights:
        raise OptionError("--colour colours point lights: give --light or --light-px too")
    if len(colours) not in (0, 1, len(lights)):
        raise OptionError(f"--colour: {len(colours)} colours for {len(lights)} lights; "
                          "accepted: one for all, or one per light")
    if colours:
        lights = [replace(li, colour=colours[0] if len(colours) == 1 else colours[i])
                  for i, li in enumerate(lights)]
    return lights or None
