"""Lights on the command line: by field angle (``--light``), by where their image lands in
the frame (``--light-px``), and their colour (``--colour``)."""

from __future__ import annotations

from dataclasses import replace

from ..errors import OptionError
from ..settings import add_options

__all__ = ["LIGHT_OPTIONS", "add_light_arguments", "lights_from_args"]


LIGHT_OPTIONS = ("light", "light_px", "colour")


def add_light_arguments(group) -> None:
    """``--light``, ``--light-px`` and ``--colour`` on a parser or argument group."""
    add_options(group, LIGHT_OPTIONS)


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
