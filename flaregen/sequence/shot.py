"""Shot files: a frame sequence's lens, settings, keyframed lights, focus and f-stop.

Takes a TOML file (or the same as a dictionary); gives a validated, immutable :class:`Shot`
whose :meth:`Shot.frames` are one :class:`Frame` per frame number: the lights, f-stop and
focus interpolated at that frame (see :mod:`.tracks`), the frame's output file, the hash of
everything that determines its pixels (written into the EXR, so that a re-run skips frames
already done with the same settings) and the key of its kernel set (frames with equal keys
share one compiled module). Every mistake is a :class:`~flaregen.errors.ShotError` naming
the file, the key and what is accepted. The format::

    lens = "double-gauss"            # bundled name, or a lens file relative to the shot
    frames = [1, 24]                 # first and last frame, inclusive
    output = "frames/flare.####.exr" # one run of '#': the zero-padded frame number

    [render]                         # options of `flaregen render`, fixed over the shot
    width = 480
    blades = 6

    [[light]]                        # one table per point light (at least one)
    interpolation = "spline"         # linear (default), spline or step
    keys = [{ frame = 1, x = 5.0, y = 2.5, intensity = 1.0 },
            { frame = 24, x = -3.0, y = 1.0 }]

    [focus]                          # optional; interpolated in dioptres (1 / distance)
    keys = [{ frame = 1, value = 3000.0 }, { frame = 24, value = inf }]

    [fstop]                          # optional
    keys = [{ frame = 1, value = 8.0 }, { frame = 24, value = 16.0 }]

    [contact]                        # optional contact sheet of every Nth frame
    every = 4

``[render]`` takes ``threads`` too; its default here is 1 (frames render in parallel, one
per worker thread). Top-level ``pixel_scale`` (default 1: EXR values are the deposited
power), ``half`` (16-bit EXRs), ``exposure`` (EV of the contact sheet, of the stored pixels as
the frames' ``flaregen_exposure_ev``; default the median
of the frames' automatic exposures) and ``lenient`` (load the lens file leniently) are
optional.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

from .._version import __version__
from ..errors import FlaregenError, ShotError
from ..lens import load_lens
from ..lens.adjust import adjusted, kernel_lens
from ..lens.identity import optical_key
from ..lens.model import Lens
from ..parsing import parse_toml
from ..render.driver import RenderSettings
from ..render.scene import PointLight, emitters_from_lights
from ..settings import RENDER_OPTIONS
from .tracks import INTERPOLATIONS, Track

__all__ = ["ContactSpec", "Frame", "Shot", "load_shot"]

TOP_KEYS = ("lens", "frames", "output", "render", "light", "focus", "fstop", "contact",
            "pixel_scale", "half", "exposure", "lenient")
REQUIRED = ("lens", "frames", "output", "light")
LIGHT_KEYS = ("keys", "interpolation", "colour")
LIGHT_KEY_FIELDS = ("frame", "x", "y", "intensity")
SCALAR_KEYS = ("keys", "interpolation")
CONTACT_KEYS = ("every", "columns", "tile_width", "path")
RENDER_KEYS = tuple(n for n in RENDER_OPTIONS)
MAX_FRAMES = 100_000
_PATTERN = re.compile(r"#+")
_LIST_OPTIONS = {"bounces", "prune"}


@dataclass(frozen=True)
class ContactSpec:
    """A contact sheet of every ``every``-th frame, ``columns`` tiles a row, each tile
    ``tile_width`` pixels wide, written to ``path`` (a PNG)."""

    every: int = 1
    columns: int = 6
    tile_width: int = 240
    path: Path = Path("contact.png")


@dataclass(frozen=True)
class Frame:
    """One frame of a shot, everything a worker needs to render and write it."""

    number: int
    path: Path
    lens: Lens
    lights: tuple[PointLight, ...]
    settings: RenderSettings
    pixel_scale: float
    half: bool
    settings_hash: str
    kernel_key: str


@dataclass(frozen=True)
class Shot:
    """A validated shot (see the module docstring); build one with :meth:`load` (a TOML
    file) or :meth:`from_dict`."""

    lens: Lens
    first: int
    last: int
    output: str
    lights: tuple[tuple[Track, tuple[float, float, float]], ...]
    settings: RenderSettings
    focus: Track | None = None
    fstop: Track | None = None
    contact: ContactSpec | None = None
    pixel_scale: float = 1.0
    half: bool = False
    exposure: float | None = None
    source: str = "<shot>"

    @classmethod
    def load(cls, path: str | Path) -> Shot:
        """Read and validate a shot file."""
        path = Path(path)
        try:
            text = path.read_text("utf-8-sig")
        except (OSError, UnicodeDecodeError) as exc:
            raise ShotError(f"{path}: cannot read the shot file "
                            f"({getattr(exc, 'strerror', None) or exc})") from None
        data = parse_toml(text, str(path), ShotError)
        return cls.from_dict(data, base=path.parent, source=str(path))

    @classmethod
    def from_dict(cls, data: dict, base: str | Path = ".", source: str = "<shot>") -> Shot:
        """Validate a shot given as a dictionary (paths relative to ``base``)."""
        return _parse(data, Path(base), source)

    @property
    def numbers(self) -> range:
        return range(self.first, self.last + 1)

    def frame_path(self, number: int) -> Path:
        """The output file of frame ``number``."""
        run = _PATTERN.search(Path(self.output).name)
        name = Path(self.output).name
        digits = f"{number:0{len(run.group())}d}"
        return Path(self.output).with_name(name[:run.start()] + digits + name[run.end():])

    def frames(self) -> list[Frame]:
        """Every frame, interpolated and checked (a frame whose f-stop or focus the lens
        cannot take is a ShotError naming the frame)."""
        return [self.frame(n) for n in self.numbers]

    def frame(self, number: int) -> Frame:
        """Frame ``number`` (see :meth:`frames`)."""
        lights = tuple(PointLight(x, y, i, colour)
                       for track, colour in self.lights for x, y, i in [track.at(number)])
        settings = self.settings
        if self.fstop is not None:
            settings = replace(settings, fstop=self.fstop.at(number)[0])
        if self.focus is not None:
            dioptres = self.focus.at(number)[0]
            settings = replace(settings, focus=math.inf if dioptres <= 0 else 1.0 / dioptres)
        try:
            settings = settings.validated()
            lens = adjusted(self.lens, settings.fstop, settings.focus)
            emitters_from_lights(lens, list(lights))  # each light inside the field
            kernel_key = optical_key(kernel_lens(self.lens, settings.focus))
        except FlaregenError as exc:
            raise ShotError(f"{self.source}: frame {number}: {exc}") from None
        return Frame(number, self.frame_path(number), self.lens, lights, settings,
                     self.pixel_scale, self.half,
                     _settings_hash(self.lens, lights, settings, self.pixel_scale, self.half),
                     kernel_key)


def load_shot(shot) -> Shot:
    """A Shot from a Shot, a shot file path or a dictionary."""
    if isinstance(shot, Shot):
        return shot
    if isinstance(shot, dict):
        return Shot.from_dict(shot)
    if isinstance(shot, str | Path):
        return Shot.load(shot)
    raise ShotError(f"a shot must be a Shot, a shot file path or a dictionary, got "
                    f"{type(shot).__name__}")


def _settings_hash(lens: Lens, lights, settings: RenderSettings, scale: float,
                   half: bool) -> str:
    """What determines a frame's pixels (the thread count does not)."""
    fields = {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)
              if f.name != "threads"}
    text = json.dumps({"lens": repr(lens), "lights": [repr(li) for li in lights],
                       "settings": {k: repr(v) for k, v in fields.items()},
                       "pixel_scale": scale, "half": half, "flaregen": __version__},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# --- parsing ------------------------------------------------------------------------------

class _Where:
    """Error messages that name the file and the key."""

    def __init__(self, source: str):
        self.source = source

    def error(self, where: str, problem: str) -> ShotError:
        return ShotError(f"{self.source}: {where}: {problem}")

    def unknown(self, table: dict, accepted: tuple[str, ...], where: str) -> None:
        extra = sorted(set(table) - set(accepted))
        if extra:
            raise self.error(where, f"unknown key {extra[0]!r}; accepted: "
                             + ", ".join(accepted))

    def table(self, value, where: str) -> dict:
        if not isinstance(value, dict):
            raise self.error(where, f"must be a table, got {_kind(value)}")
        return value

    def number(self, value, where: str, lo: float = -math.inf, hi: float = math.inf,
               finite: bool = True) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or (
                finite and not math.isfinite(value)) or not lo <= value <= hi or math.isnan(
                value):
            span = "" if (lo, hi) == (-math.inf, math.inf) else f" in {lo:g}..{hi:g}"
            raise self.error(where, f"must be a {'finite ' if finite else ''}number{span}, "
                             f"got {value!r}")
        return float(value)

    def integer(self, value, where: str, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self.error(where, f"must be an integer in {lo}..{hi}, got {value!r}")
        return value


def _kind(value) -> str:
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), type(value).__name__)


def _parse(data: dict, base: Path, source: str) -> Shot:
    w = _Where(source)
    w.table(data, "the shot")
    w.unknown(data, TOP_KEYS, "the shot")
    for key in REQUIRED:
        if key not in data:
            raise w.error("the shot", f"missing key {key!r} (required: "
                          + ", ".join(REQUIRED) + ")")
    first, last = _frames(w, data["frames"])
    lens = _lens(w, data["lens"], base, bool(data.get("lenient", False)))
    settings = _render(w, data.get("render", {}))
    lights = _lights(w, data["light"])
    focus = _scalar(w, data["focus"], "focus", _check_focus) if "focus" in data else None
    fstop = _scalar(w, data["fstop"], "fstop", _check_fstop) if "fstop" in data else None
    for name, track in (("focus", focus), ("fstop", fstop)):
        if track is not None and getattr(settings, name) is not None:
            raise w.error(f"[render] {name}", f"is also keyframed in [{name}]; give one")
    scale = w.number(data.get("pixel_scale", 1.0), "pixel_scale", 2.0**-126, 2.0**126)
    if not math.log2(scale).is_integer():
        raise w.error("pixel_scale", f"must be a power of two (exact in float), got {scale!r}")
    exposure = data.get("exposure")
    if exposure is not None:
        exposure = w.number(exposure, "exposure", -200, 200)
    for flag in ("half", "lenient"):
        if not isinstance(data.get(flag, False), bool):
            raise w.error(flag, f"must be true or false, got {data[flag]!r}")
    if data.get("half") and "pixel_scale" not in data:
        raise w.error("half", "half floats lose values below 6e-8, which unscaled power "
                      "per pixel often is: give pixel_scale too (a power of two such as "
                      "268435456 = 2^28; `flaregen render` prints the one it picks)")
    output = _output(w, data["output"], base)
    contact = _contact(w, data["contact"], base, output) if "contact" in data else None
    return Shot(lens, first, last, output, lights, settings, focus, fstop, contact, scale,
                bool(data.get("half", False)), exposure, source)


def _frames(w: _Where, value) -> tuple[int, int]:
    if not (isinstance(value, list) and len(value) == 2):
        raise w.error("frames", f"must be [FIRST, LAST] (inclusive), got {value!r}")
    first = w.integer(value[0], "frames[0]", 0, 10**8)
    last = w.integer(value[1], "frames[1]", 0, 10**8)
    if last < first:
        raise w.error("frames", f"the range [{first}, {last}] is reversed; accepted: "
                      "[FIRST, LAST] with FIRST <= LAST")
    if last - first + 1 > MAX_FRAMES:
        raise w.error("frames", f"{last - first + 1} frames; at most {MAX_FRAMES}")
    return first, last


def _lens(w: _Where, value, base: Path, lenient: bool) -> Lens:
    if not isinstance(value, str) or not value.strip():
        raise w.error("lens", f"must be a bundled lens name or a lens file, got {value!r}")
    candidate = base / value
    spec = candidate if candidate.suffix and candidate.is_file() else value
    try:
        return load_lens(spec, lenient=lenient)
    except FlaregenError as exc:
        raise w.error(f"lens {value!r}", str(exc)) from None


def _render(w: _Where, value) -> RenderSettings:
    table = w.table(value, "[render]")
    w.unknown(table, RENDER_KEYS, "[render]")
    options = {"threads": 1}  # frames run in parallel, one per worker thread
    for name in ("per_light", "piecewise"):
        if table.get(name):  # their kernels follow the lights, which move between frames
            raise w.error(f"[render] {name}", "kernels fitted to each light's direction are "
                          "not built per frame; a shot renders with the polynomial kernels "
                          "of [render] degree (render single frames with flaregen render "
                          "--piecewise)")
    for name, v in table.items():
        if name in _LIST_OPTIONS:
            v = tuple(v) if isinstance(v, list) else (v,) if name == "prune" else v
        options[name] = v
    try:
        return replace(RenderSettings(), **options).validated()
    except (FlaregenError, TypeError) as exc:
        raise w.error("[render]", str(exc)) from None


def _keys(w: _Where, table: dict, where: str, fields: tuple[str, ...], required: tuple,
          check) -> Track:
    w.unknown(table, LIGHT_KEYS if "x" in fields else SCALAR_KEYS, where)
    interpolation = table.get("interpolation", "linear")
    if interpolation not in INTERPOLATIONS:
        raise w.error(f"{where} interpolation", f"{interpolation!r} is not one of "
                      + ", ".join(INTERPOLATIONS))
    keys = table.get("keys")
    if not isinstance(keys, list) or not keys:
        raise w.error(where, "missing key 'keys': an array of key tables, e.g. "
                      "[{ " + ", ".join(f"{f} = ..." for f in required) + " }]")
    frames, values = [], []
    for i, key in enumerate(keys):
        here = f"{where} keys[{i}]"
        w.table(key, here)
        w.unknown(key, fields, here)
        for f in required:
            if f not in key:
                raise w.error(here, f"missing key {f!r} (required: {', '.join(required)})")
        frame = w.integer(key["frame"], f"{here} frame", 0, 10**8)
        if frames and frame <= frames[-1]:
            raise w.error(f"{here} frame", f"{frame} does not come after the previous key's "
                          f"frame {frames[-1]}; key frames must increase strictly")
        frames.append(frame)
        values.append(check(w, key, here))
    return Track(tuple(frames), tuple(values), interpolation)


def _light_values(w: _Where, key: dict, here: str) -> tuple[float, float, float]:
    return (w.number(key["x"], f"{here} x", -89.0, 89.0),
            w.number(key["y"], f"{here} y", -89.0, 89.0),
            _positive(w, key.get("intensity", 1.0), f"{here} intensity"))


def _positive(w: _Where, value, where: str) -> float:
    value = w.number(value, where, 0.0, 1e15)
    if value <= 0:
        raise w.error(where, f"must be a number > 0 (up to 1e15), got {value!r}; a light "
                      "that fades out ends at a small intensity")
    return value


def _lights(w: _Where, value) -> tuple:
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list) or not value:
        raise w.error("light", "must be one or more [[light]] tables")
    out = []
    for n, table in enumerate(value, start=1):
        where = f"[[light]] {n}"
        w.table(table, where)
        track = _keys(w, table, where, LIGHT_KEY_FIELDS, ("frame", "x", "y"), _light_values)
        colour = table.get("colour", [1.0, 1.0, 1.0])
        if not (isinstance(colour, list) and len(colour) == 3):
            raise w.error(f"{where} colour", f"must be [R, G, B], got {colour!r}")
        out.append((track, tuple(w.number(c, f"{where} colour", 0.0, 1e6) for c in colour)))
    return tuple(out)


def _check_focus(w: _Where, key: dict, here: str) -> tuple[float]:
    distance = w.number(key["value"], f"{here} value", 1e-3, math.inf, finite=False)
    return (1.0 / distance,)  # dioptres (per mm): infinity is 0


def _check_fstop(w: _Where, key: dict, here: str) -> tuple[float]:
    return (w.number(key["value"], f"{here} value", 0.5, 128.0),)


def _scalar(w: _Where, value, name: str, check) -> Track:
    return _keys(w, w.table(value, f"[{name}]"), f"[{name}]", ("frame", "value"),
                 ("frame", "value"), check)


def _output(w: _Where, value, base: Path) -> str:
    if not isinstance(value, str) or not value.strip():
        raise w.error("output", f"must be a file pattern such as 'frames/flare.####.exr', "
                      f"got {value!r}")
    path = base / value
    runs = _PATTERN.findall(path.name)
    if len(runs) != 1 or "#" in str(path.parent):
        raise w.error("output", f"{value!r} needs exactly one run of '#' in the file name "
                      "(the frame number), e.g. 'frames/flare.####.exr'")
    if path.suffix.lower() != ".exr":
        raise w.error("output", f"{value!r} must end in .exr")
    if path.parent.exists() and not path.parent.is_dir():
        raise w.error("output", f"{path.parent} is not a folder")
    return str(path)


def _contact(w: _Where, value, base: Path, output: str) -> ContactSpec:
    table = w.table(value, "[contact]")
    w.unknown(table, CONTACT_KEYS, "[contact]")
    default = Path(output).parent / "contact.png"
    path = base / table["path"] if "path" in table else default
    if not isinstance(table.get("path", ""), str) or path.suffix.lower() != ".png":
        raise w.error("[contact] path", f"must be a .png file name, got {table.get('path')!r}")
    return ContactSpec(w.integer(table.get("every", 1), "[contact] every", 1, MAX_FRAMES),
                       w.integer(table.get("columns", 6), "[contact] columns", 1, 64),
                       w.integer(table.get("tile_width", 240), "[contact] tile_width", 16,
                                 4096), path)
