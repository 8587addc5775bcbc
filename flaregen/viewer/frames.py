"""The live viewer's frames: a page's query in, a tone-mapped PNG of the flare out.

:func:`parse_query` turns the page's query string (light position, f-stop, blades, coating,
exposure) into a :class:`FrameRequest`, refusing a bad value with an
:class:`~flaregen.errors.OptionError` that names it; :class:`FrameMaker` renders requests
through one :class:`~flaregen.render.session.Session` (one at a time: a session's caches are
not shared between threads) and encodes them as PNG, with the times the page shows.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from urllib.parse import parse_qs

from ..errors import OptionError
from ..render.exposure import auto_exposure_ev, pixel_scale
from ..render.images import encode_png, tone_map
from ..render.scene import PointLight

__all__ = ["Frame", "FrameMaker", "FrameRequest", "parse_query"]

PNG_LEVEL = 1  # zlib level of the frames: fast; the page redraws many of them
FIELDS = ("tx", "ty", "fstop", "blades", "coating", "exposure")


@dataclass(frozen=True)
class FrameRequest:
    """One frame: the light's field angles (degrees), the lens settings (None: the
    session's), and the exposure in EV of the stored pixels, as ``flaregen render
    --exposure`` (None: automatic)."""

    tx: float
    ty: float
    fstop: float | None = None
    blades: int | None = None
    coating: str | None = None
    exposure: float | None = None

    def changes(self) -> dict:
        """The settings this request sets."""
        return {k: v for k, v in (("fstop", self.fstop), ("blades", self.blades),
                                  ("coating", self.coating)) if v is not None}


@dataclass(frozen=True)
class Frame:
    """A rendered frame: PNG bytes, the exposure used (EV) and times in milliseconds."""

    png: bytes
    exposure: float
    render_ms: float
    native_ms: float
    total_ms: float


def _number(name: str, text: str, low: float, high: float) -> float:
    try:
        value = float(text)
    except ValueError:
        raise OptionError(f"{name}: {text!r} is not a number") from None
    if not (math.isfinite(value) and low <= value <= high):
        raise OptionError(f"{name} must be a number in {low:g}..{high:g}, got {text!r}")
    return value


def parse_query(query: str) -> FrameRequest:
    """The request of a query string ``tx=..&ty=..[&fstop=..][&blades=..][&coating=..]
    [&exposure=..]``; empty values and ``auto`` leave a setting at the session's."""
    try:
        values = parse_qs(query, keep_blank_values=True, strict_parsing=bool(query),
                          max_num_fields=16)
    except ValueError as exc:
        raise OptionError(f"bad query string {query!r}: {exc}") from None
    unknown = sorted(set(values) - set(FIELDS))
    if unknown:
        raise OptionError(f"unknown parameter(s) {', '.join(unknown)}; accepted: "
                          f"{', '.join(FIELDS)}")
    text = {k: v[-1].strip() for k, v in values.items()}
    given = {k: v for k, v in text.items() if v not in ("", "auto")}
    for name in ("tx", "ty"):
        if name not in given:
            raise OptionError(f"{name} (the light's field angle in degrees) is missing")
    blades = None
    if "blades" in given:
        blades = round(_number("blades", given["blades"], 0, 64))
        if blades != float(given["blades"]):
            raise OptionError(f"blades must be a whole number, got {given['blades']!r}")
    coating = given.get("coating")  # checked with the other settings by the session
    return FrameRequest(
        tx=_number("tx", given["tx"], -89.0, 89.0), ty=_number("ty", given["ty"], -89.0, 89.0),
        fstop=_number("fstop", given["fstop"], 0.5, 128.0) if "fstop" in given else None,
        blades=blades, coating=coating,
        exposure=_number("exposure", given["exposure"], -200.0, 200.0)
        if "exposure" in given else None)


class FrameMaker:
    """Renders requests through ``session`` (see the module docstring)."""

    def __init__(self, session):
        self.session = session
        self._lock = threading.Lock()

    def render(self, request: FrameRequest) -> Frame:
        """The PNG frame of ``request``; OptionError (or another FlaregenError) when the
        request is refused (a light outside the field, a bad setting)."""
        t0 = time.perf_counter()
        light = PointLight(request.tx, request.ty, 1.0)
        with self._lock:
            result = self.session.render(light, **request.changes())
        # EV of the stored pixels, as `flaregen render --exposure` means it (the EXR's pixels
        # are the power times pixel_scale): the same number gives the same picture in both
        shift = math.log2(pixel_scale(result.image, result.ghost_image))
        ev = (request.exposure if request.exposure is not None
              else auto_exposure_ev(result.image, result.ghost_image) - shift)
        png = encode_png(tone_map(result.image, 2.0 ** (ev + shift)), PNG_LEVEL)
        s = result.stats
        return Frame(png, ev, 1e3 * s["wall_seconds"], 1e3 * s["native_seconds"],
                     1e3 * (time.perf_counter() - t0))
