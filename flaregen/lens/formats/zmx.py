"""Reader of sequential Zemax OpticStudio ``.zmx`` lens files.

Takes the file's bytes (or text) and returns the lens spec dictionary that
:func:`flaregen.lens.spec.lens_from_dict` validates, like
:func:`flaregen.lens.formats.fx.parse_fx`.
Lengths come out in millimetres. Every refusal raises :class:`~flaregen.errors.LensSpecError`
naming the file, the surface (Zemax numbering: 0 is the object, the last is the image) and the
operand.

Format (facts from the OpticStudio manual's file description and public readers): one operand
per line; system operands start in column 0, a ``SURF n`` line opens surface n and its indented
lines follow. Read here:

- ``UNIT MM|CM|IN|METER ...`` (lens unit, converted to mm); ``MODE SEQ`` (``NSC`` is refused);
  ``NAME``; ``GCAT`` (catalogue order, used to choose among makers); ``FTYP type ...`` with
  ``XFLN``/``YFLN`` (or ``XFLD``/``YFLD``) for the field; the system aperture: ``ENPD d``
  (entrance pupil diameter), ``FNUM f`` (taken as EFL / EPD), ``OBNA na`` (finite objects) or
  ``FLOA`` (float by stop size); the last of these in the file wins.
- Surfaces: ``TYPE STANDARD`` only; ``CURV c`` (1 / lens unit); ``DISZ t`` (``INFINITY`` only
  on the object); ``GLAS name solve pickup nd vd ...`` (solve 0 fixed, 1 model glass from
  nd / vd, 2 pickup of surface ``pickup``'s glass; ``MIRROR`` is refused); ``DIAM sd solve ...``
  (semi-diameter; solve 1 is a user-fixed value, any other solve is automatic, a pickup or a
  maximum and is solved here, see :func:`solve_semi_apertures`; solved values of two
  consecutive surfaces whose edges would cross are reduced to the crossing height, with a
  warning); ``CLAP rmin rmax`` /
  ``FLAP rmin rmax`` (circular clear aperture, used as the semi-aperture); ``STOP``;
  ``COAT MGF2`` (flaregen's quarter-wave MgF2). ``CONI`` and ``PARM`` values must be 0.
- Glass names resolve through flaregen's catalogue, then :mod:`flaregen.lens.vendor`, both only
  when the catalogue n_d agrees with the GLAS line's; otherwise the Cauchy model from the line's
  (nd, vd) with a :class:`ZmxWarning` naming the glass and the surface.
- ENPD / FNUM / OBNA / FLOA give the entrance pupil radius; for a finite object it is turned
  into the radius of the beam on the first vertex's plane, flaregen's ``entrance_radius``.
- The object surface gives ``object_distance``; the last lens surface's ``DISZ`` (the distance
  to the image surface) is kept as its nominal thickness, and the sensor stays at the paraxial
  focus unless ``sensor_from_file=True``. The image surface's ``DIAM`` is not used: the sensor
  keeps flaregen's default 36 mm width.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

from ...errors import GlassError, LensSpecError
from .. import paraxial
from ..glass import ConstantMedium, Medium
from ..media import resolve_medium
from ..model import Sensor
from ..vendor import match_glass

__all__ = ["DIAM_MARGIN", "ZmxWarning", "decode_zmx", "entrance_pupil_z", "parse_zmx",
           "pupil_to_vertex_radius", "solve_semi_apertures"]

UNITS_MM = {"MM": 1.0, "CM": 10.0, "IN": 25.4, "METER": 1000.0, "M": 1000.0}
#: Solved clear semi-apertures are (|y_marginal| + |y_chief|) times this factor (2 % margin).
DIAM_MARGIN = 1.02
DESIGN_WAVELENGTH_NM = 550.0
_APERTURE_OPERANDS = ("ENPD", "FNUM", "OBNA", "FLOA")
_NAMED_GLASS_SOLVES = {0, 3, 4}  # fixed, substitute, offset: the named glass is used


class ZmxWarning(UserWarning):
    """Something in a .zmx file that flaregen reads approximately or ignores."""


@dataclass
class _Surf:
    """One SURF block, in the file's units until :func:`_to_mm`."""

    number: int
    kind: str = "STANDARD"
    curv: float = 0.0
    disz: float = 0.0
    glass: list[str] | None = None
    diam: float = 0.0
    diam_fixed: bool = False
    clap: float | None = None
    stop: bool = False
    coating: str | None = None


@dataclass
class _System:
    unit: float = 1.0
    name: str = ""
    makers: tuple[str, ...] = ()
    aperture: tuple[str, float] | None = None
    field_type: int = 0
    field_count: int | None = None
    fields: dict[str, list[float]] = field(default_factory=dict)
    surfaces: list[_Surf] = field(default_factory=list)


def _utf16(data: bytes, codec: str, source: str) -> str:
    try:
        return data.decode(codec)
    except UnicodeDecodeError as exc:
        raise LensSpecError(f"{source}: not valid UTF-16 text ({exc.reason} at byte "
                            f"{exc.start} of {len(data)}); accepted: a .zmx file in UTF-16, "
                            "UTF-8 or latin-1") from None


def decode_zmx(data: bytes | str, source: str = "<zmx>") -> str:
    """The text of a .zmx file: UTF-16 (LE/BE, with or without BOM; LensSpecError naming
    ``source`` if it does not decode, e.g. an odd number of bytes), UTF-8 or latin-1."""
    if isinstance(data, str):
        return data.lstrip("\ufeff").replace("\x00", "")
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        return _utf16(data, "utf-16", source).lstrip("\ufeff")
    if data.startswith(b"\xef\xbb\xbf"):
        return data[3:].decode("utf-8", errors="replace")
    head = data[:200]
    if head and head.count(b"\x00") > len(head) // 4:
        odd_nuls = head[1::2].count(b"\x00")
        return _utf16(data, "utf-16-le" if odd_nuls >= head[0::2].count(b"\x00")
                      else "utf-16-be", source)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


class _Reader:
    """Line-by-line reader that knows where it is, for error messages."""

    def __init__(self, source: str):
        self.source = source

    def error(self, surface: int | None, operand: str, message: str) -> LensSpecError:
        where = f"surface {surface} " if surface is not None else ""
        return LensSpecError(f"{self.source}: {where}{operand}: {message}")

    def number(self, tokens: list[str], i: int, surface: int | None, *,
               default: float | None = None) -> float:
        if len(tokens) <= i:
            if default is not None:
                return default
            raise self.error(surface, tokens[0], f"expected a value in field {i}, got "
                                                 f"{' '.join(tokens)!r}")
        try:
            return float(tokens[i].replace(",", "."))
        except ValueError:
            raise self.error(surface, tokens[0], f"{tokens[i]!r} is not a number") from None

    def integer(self, tokens: list[str], i: int, surface: int | None, *,
                default: int | None = None) -> int:
        """Field ``i`` as a whole number (e.g. a surface number or a solve type)."""
        value = self.number(tokens, i, surface, default=None if default is None
                            else float(default))
        if not (math.isfinite(value) and value == int(value) and abs(value) < 2**31):
            raise self.error(surface, tokens[0], f"{tokens[i]!r} is not a whole number")
        return int(value)


def _read_system_line(r: _Reader, sys_: _System, tokens: list[str]) -> None:
    op = tokens[0]
    if op == "UNIT" and len(tokens) > 1:
        unit = tokens[1].upper()
        if unit not in UNITS_MM:
            raise r.error(None, "UNIT", f"lens unit {tokens[1]!r} is not supported; accepted: "
                                        "MM, CM, IN, METER")
        sys_.unit = UNITS_MM[unit]
    elif op == "MODE" and len(tokens) > 1 and tokens[1].upper() != "SEQ":
        raise r.error(None, "MODE", f"{tokens[1]!r}: only sequential (SEQ) files are read")
    elif op == "NAME":
        sys_.name = " ".join(tokens[1:]).strip().strip('"')
    elif op == "GCAT":
        sys_.makers = tuple(t.lower() for t in tokens[1:])
    elif op in _APERTURE_OPERANDS:
        value = 0.0 if op == "FLOA" else r.number(tokens, 1, None)
        sys_.aperture = (op, value)
    elif op == "FTYP":
        sys_.field_type = r.integer(tokens, 1, None, default=0)
        if len(tokens) > 3:
            sys_.field_count = r.integer(tokens, 3, None)
    elif op in ("XFLN", "YFLN", "XFLD", "YFLD"):
        sys_.fields[op[0]] = [r.number(tokens, i, None) for i in range(1, len(tokens))]


def _read_surface_line(r: _Reader, s: _Surf, tokens: list[str]) -> None:
    op, n = tokens[0], s.number
    if op == "TYPE":
        s.kind = tokens[1].upper() if len(tokens) > 1 else "STANDARD"
        if s.kind != "STANDARD":
            raise r.error(n, "TYPE", f"surface type {tokens[1]!r} is not supported; flaregen "
                                     "models spherical surfaces (TYPE STANDARD) only")
    elif op == "CURV":
        s.curv = r.number(tokens, 1, n)
    elif op in ("CONI", "PARM"):
        value = r.number(tokens, 1 if op == "CONI" else 2, n, default=0.0)
        if value != 0.0:
            what = "conic constant" if op == "CONI" else f"parameter {tokens[1]}"
            raise r.error(n, op, f"{what} = {value:g}: aspheric and other non-spherical "
                                 "surfaces are not supported (accepted: 0)")
    elif op == "DISZ":
        infinite = len(tokens) > 1 and tokens[1].upper().startswith("INF")
        s.disz = math.inf if infinite else r.number(tokens, 1, n)
    elif op == "GLAS":
        if len(tokens) < 2:
            raise r.error(n, "GLAS", "missing glass name")
        if tokens[1].upper() == "MIRROR":
            raise r.error(n, "GLAS", "MIRROR surfaces are not supported; flaregen models "
                                     "refracting lenses (a glass name, or no GLAS for air)")
        s.glass = tokens[1:]
    elif op == "DIAM":
        s.diam = r.number(tokens, 1, n)
        s.diam_fixed = len(tokens) > 2 and tokens[2] == "1"
    elif op in ("CLAP", "FLAP"):
        s.clap = r.number(tokens, 2, n)
    elif op == "STOP":
        s.stop = True
    elif op == "COAT" and len(tokens) > 1:
        s.coating = tokens[1]
    elif op in ("SQAP", "ELAP", "OBSC", "SQOB", "ELOB", "SPID", "USAP", "OBDC"):
        warnings.warn(f"{r.source}: surface {n} {op}: non-circular or decentred apertures "
                      "are not modelled; the circular semi-diameter is used", ZmxWarning,
                      stacklevel=4)


def _read(text: str, source: str) -> _System:
    r = _Reader(source)
    sys_ = _System()
    current: _Surf | None = None
    for raw in text.splitlines():
        tokens = raw.split()
        if not tokens:
            continue
        if raw[0] in " \t" and current is not None:
            _read_surface_line(r, current, tokens)
            continue
        current = None
        if tokens[0] == "SURF":
            number = r.integer(tokens, 1, None)
            if number != len(sys_.surfaces):
                raise r.error(None, "SURF", f"surfaces must be numbered 0, 1, 2, ...; "
                                            f"expected {len(sys_.surfaces)}, got {tokens[1]!r}")
            current = _Surf(number)
            sys_.surfaces.append(current)
        else:
            _read_system_line(r, sys_, tokens)
    if len(sys_.surfaces) < 3:
        raise r.error(None, "SURF", f"found {len(sys_.surfaces)} SURF blocks; a lens needs the "
                                    "object, at least one lens surface and the image")
    return sys_


def _to_mm(sys_: _System) -> None:
    u = sys_.unit
    for s in sys_.surfaces:
        s.curv /= u
        s.disz *= u
        s.diam *= u
        s.clap = None if s.clap is None else s.clap * u
    if sys_.aperture and sys_.aperture[0] == "ENPD":
        sys_.aperture = ("ENPD", sys_.aperture[1] * u)
    if sys_.field_type in (1, 2, 3):
        sys_.fields = {k: [v * u for v in vals] for k, vals in sys_.fields.items()}


def _medium(r: _Reader, s: _Surf, media: dict[int, object], makers: tuple[str, ...]):
    """The medium after surface ``s``: "air", a glass name, a Medium or an {nd, vd} table."""
    if s.glass is None:
        return "air"
    name, n = s.glass[0], s.number
    solve = r.integer(s.glass, 1, n, default=0)
    nd = r.number(s.glass, 3, n, default=0.0)
    vd = r.number(s.glass, 4, n, default=0.0)
    if solve == 2:
        source = r.integer(s.glass, 2, n)
        if source not in media:
            raise r.error(n, "GLAS", f"pickup from surface {source}, which is not an earlier "
                                     "lens surface")
        return media[source]
    if solve == 1 or name.upper() == "___BLANK":
        label = "model" if name.upper() == "___BLANK" else name
        if not 1.0 <= nd <= 3.0:
            raise r.error(n, "GLAS", f"model glass nd = {nd:g} outside 1-3")
        if vd == 0.0:
            return ConstantMedium(name=label, n=nd)
        return {"name": label, "nd": nd, "vd": vd}
    if solve not in _NAMED_GLASS_SOLVES:
        raise r.error(n, "GLAS", f"glass solve type {solve} is not supported; accepted: 0 "
                                 "(fixed), 1 (model), 2 (pickup), 3 (substitute), 4 (offset)")
    if name.upper() == "AIR":
        return "air"
    glass = match_glass(name, nd=nd if nd > 1.0 else None, makers=makers)
    if glass is not None:
        return glass.name if _is_catalogue_name(glass) else glass
    if not (1.0 < nd <= 3.0 and vd > 0.0):
        raise r.error(n, "GLAS", f"glass {name!r} is in no known catalogue and the line gives "
                                 f"no usable nd / vd (nd = {nd:g}, vd = {vd:g}) to model it")
    warnings.warn(f"{r.source}: surface {n} GLAS: glass {name!r} is not in flaregen's or an "
                  f"installed vendor catalogue (or its n_d differs from the file's); using the "
                  f"Cauchy model from nd = {nd:g}, vd = {vd:g}", ZmxWarning, stacklevel=3)
    return {"name": name, "nd": nd, "vd": vd}


def _is_catalogue_name(glass: Medium) -> bool:
    try:
        return resolve_medium(glass.name) is glass
    except GlassError:
        return False


def _field_angle(sys_: _System, efl: float, object_distance: float, z_ep: float) -> float:
    """The field edge as an angle in radians: the file's largest field, else the default
    sensor's half-diagonal over the EFL."""
    count = sys_.field_count
    xs, ys = sys_.fields.get("X", [])[:count], sys_.fields.get("Y", [])[:count]
    n = max(len(xs), len(ys))
    radii = [math.hypot(xs[i] if i < len(xs) else 0.0, ys[i] if i < len(ys) else 0.0)
             for i in range(n)]
    edge = max(radii, default=0.0)
    if edge > 0.0 and sys_.field_type in (0, 4):
        return math.radians(edge)
    if edge > 0.0 and sys_.field_type == 1 and math.isfinite(object_distance):
        return math.atan(edge / (object_distance + z_ep))
    if edge > 0.0 and sys_.field_type in (2, 3) and math.isfinite(efl):
        return math.atan(edge / abs(efl))
    return math.atan(Sensor().half_diagonal_mm / abs(efl)) if math.isfinite(efl) else 0.0


def _trace(curv, thick, indices, y: float, u: float) -> list[float]:
    """Paraxial ray heights at each vertex for the ray (y, u) on the plane z = 0."""
    heights = []
    for i, c in enumerate(curv):
        heights.append(y)
        n1, n2 = indices[i], indices[i + 1]
        u = c * (n1 - n2) / n2 * y + n1 / n2 * u
        y = y + thick[i] * u
    return heights


def solve_semi_apertures(curv, thick, indices, stop: int | None, entrance_radius: float,
                         field_rad: float, object_distance: float) -> list[float]:
    """Clear semi-apertures (mm) from two paraxial rays, one per surface.

    The marginal ray leaves the axial object point through the rim of the entrance pupil
    (radius ``entrance_radius``); the chief ray leaves at the field edge (angle ``field_rad``)
    through the pupil's centre, so it crosses the stop's centre. The semi-aperture of a surface
    is (|y_marginal| + |y_chief|) * :data:`DIAM_MARGIN`; at the stop it is |y_marginal| exactly.
    """
    z_ep = entrance_pupil_z(curv, thick, indices, stop)
    u_chief = math.tan(field_rad)
    chief = _trace(curv, thick, indices, -z_ep * u_chief, u_chief)
    if math.isinf(object_distance):
        marginal = _trace(curv, thick, indices, entrance_radius, 0.0)
    else:
        u = entrance_radius / (z_ep + object_distance)
        marginal = _trace(curv, thick, indices, u * object_distance, u)
    out = []
    for i, (ym, yc) in enumerate(zip(marginal, chief, strict=True)):
        out.append(abs(ym) if i == stop else (abs(ym) + abs(yc)) * DIAM_MARGIN)
    return out


def entrance_pupil_z(curv, thick, indices, stop: int | None) -> float:
    """z (mm from the first vertex) of the paraxial entrance pupil (0 without a stop)."""
    if not stop:
        return 0.0
    h_y = _trace(curv, thick, indices, 1.0, 0.0)[stop]
    h_u = _trace(curv, thick, indices, 0.0, 1.0)[stop]
    if h_y == 0.0:
        return math.inf
    return h_u / h_y  # the ray (-z u, u) meets the stop's centre: -z h_y + h_u = 0


def pupil_to_vertex_radius(radius: float, z_ep: float, object_distance: float) -> float:
    """The beam's radius on the plane z = 0 (flaregen's entrance disc) for an entrance pupil of
    ``radius`` at ``z_ep``: the same for an object at infinity, else scaled by d / (d + z_ep)
    along the cone from the axial object point."""
    if math.isinf(object_distance):
        return radius
    return radius * object_distance / (object_distance + z_ep)


def _entrance_radius(r: _Reader, sys_: _System, curv, thick, indices, stop, stop_sa,
                     efl: float, object_distance: float) -> float:
    """Entrance pupil radius (mm) from the file's aperture operand."""
    kind, value = sys_.aperture or ("FLOA", 0.0)
    if kind == "ENPD":
        if value <= 0.0:
            raise r.error(None, "ENPD", f"entrance pupil diameter {value:g} must be > 0")
        return value / 2.0
    if kind == "FNUM":
        if value <= 0.0 or not math.isfinite(efl):
            raise r.error(None, "FNUM", f"F/# {value:g} needs a positive value and a finite EFL")
        return abs(efl) / (2.0 * value)
    z_ep = entrance_pupil_z(curv, thick, indices, stop)
    if kind == "OBNA":
        if math.isinf(object_distance) or not 0.0 < value < 1.0:
            raise r.error(None, "OBNA", f"object NA {value:g} needs a finite object distance "
                                        "and 0 < NA < 1")
        return value / math.sqrt(1.0 - value * value) * (object_distance + z_ep)
    if stop is None or stop_sa is None:
        raise r.error(None, "aperture", "the system aperture floats by stop size (FLOA, or no "
                                        "ENPD/FNUM/OBNA line) but no surface is a STOP with a "
                                        "fixed DIAM or a CLAP; accepted: ENPD, FNUM, OBNA")
    unit = solve_semi_apertures(curv, thick, indices, stop, 1.0, 0.0, object_distance)[stop]
    return stop_sa / unit


def _index(r: _Reader, number: int, medium) -> float:
    """The index at 550 nm of the medium after surface ``number``."""
    try:
        return float(resolve_medium(medium).index(DESIGN_WAVELENGTH_NM))
    except GlassError as exc:
        raise r.error(number, "GLAS", str(exc)) from None


def parse_zmx(data: bytes | str, source: str = "<zmx>", *, sensor_from_file: bool = False
              ) -> dict:
    """Parse a sequential .zmx file into a lens spec dictionary (see the module docstring).

    ``sensor_from_file``: put the sensor at the file's image surface (the last DISZ) instead of
    flaregen's default paraxial focus at 550 nm.
    """
    r = _Reader(source)
    sys_ = _read(decode_zmx(data, source), source)
    _to_mm(sys_)
    obj, lens_surfs = sys_.surfaces[0], sys_.surfaces[1:-1]
    if obj.glass is not None and obj.glass[0].upper() != "AIR":
        raise r.error(0, "GLAS", "the object must be in air")
    if math.isfinite(obj.disz) and obj.disz <= 0.0:
        raise r.error(0, "DISZ", f"object distance {obj.disz:g} mm must be > 0 or INFINITY")
    for s in lens_surfs:
        if math.isinf(s.disz):
            raise r.error(s.number, "DISZ", "INFINITY is accepted only on the object surface")
    media: dict[int, object] = {}
    for s in lens_surfs:
        media[s.number] = _medium(r, s, media, sys_.makers)
    stops = [s.number for s in lens_surfs if s.stop]
    if sys_.surfaces[-1].stop:
        raise r.error(sys_.surfaces[-1].number, "STOP", "the image surface cannot be the stop")
    if len(stops) > 1:
        raise r.error(stops[1], "STOP", f"surfaces {', '.join(map(str, stops))} are all marked "
                      "STOP; a lens has one aperture stop")
    stop = stops[0] - 1 if stops else None

    curv = [s.curv for s in lens_surfs]
    thick = [s.disz for s in lens_surfs]
    indices = [1.0] + [_index(r, s.number, media[s.number]) for s in lens_surfs]
    efl, _ = paraxial.efl_and_bfl(curv, thick, indices)
    object_distance = obj.disz
    fixed = [s.clap if s.clap is not None else (s.diam if s.diam_fixed and s.diam > 0 else None)
             for s in lens_surfs]
    entrance = _entrance_radius(r, sys_, curv, thick, indices, stop,
                                None if stop is None else fixed[stop], efl, object_distance)
    z_ep = entrance_pupil_z(curv, thick, indices, stop)
    solved = solve_semi_apertures(curv, thick, indices, stop, entrance,
                                  _field_angle(sys_, efl, object_distance, z_ep),
                                  object_distance)
    surfaces = [_surface_dict(r, s, media[s.number], fixed[i], solved[i], i == stop)
                for i, s in enumerate(lens_surfs)]
    _limit_overlaps(r, lens_surfs, surfaces, [f is None for f in fixed])
    spec: dict = {"name": sys_.name or _stem(source), "description": f"read from {source}",
                  "object_distance": object_distance,
                  "entrance_radius": pupil_to_vertex_radius(entrance, z_ep, object_distance),
                  "surfaces": surfaces}
    if sensor_from_file:
        spec["sensor"] = {"distance": lens_surfs[-1].disz}
    return spec


def _surface_dict(r: _Reader, s: _Surf, medium, fixed: float | None, solved: float,
                  is_stop: bool) -> dict:
    radius = math.inf if s.curv == 0.0 else 1.0 / s.curv
    sa = fixed if fixed is not None else solved
    if sa > abs(radius):
        warnings.warn(f"{r.source}: surface {s.number} DIAM: semi-aperture {sa:.4g} mm "
                      f"exceeds |R| = {abs(radius):.4g} mm; clamped to |R|", ZmxWarning,
                      stacklevel=3)
        sa = abs(radius)
    out = {"radius": radius, "thickness": s.disz, "medium": medium, "semi_aperture": sa}
    if is_stop:
        out["stop"] = True
    if s.coating is not None and s.coating.upper() == "MGF2":
        out["coating"] = "MgF2"
    return out


def _sag(radius: float, h: float) -> float:
    if math.isinf(radius):
        return 0.0
    return radius - math.copysign(math.sqrt(max(radius * radius - h * h, 0.0)), radius)


def _limit_overlaps(r: _Reader, zsurfs: list[_Surf], surfaces: list[dict],
                    solved: list[bool]) -> None:
    """Shrink solved semi-apertures where two consecutive surfaces would cross.

    For a pair whose edge gap t + sag2(h) - sag1(h) at the smaller semi-aperture is negative,
    every solved semi-aperture of the pair is reduced to the height where the gap is zero
    (bisection), less 0.1 %. Fixed (file) values are left to the lens validator.
    """
    for i in range(len(surfaces) - 1):
        a, b = surfaces[i], surfaces[i + 1]
        if not (solved[i] or solved[i + 1]):
            continue

        def gap(h, a=a, b=b):
            return a["thickness"] + _sag(b["radius"], h) - _sag(a["radius"], h)

        top = min(a["semi_aperture"], b["semi_aperture"])
        if gap(top) >= 0.0 or gap(0.0) <= 0.0:
            continue
        lo, hi = 0.0, top
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) >= 0.0 else (lo, mid)
        limit = lo * 0.999
        for k, entry in ((i, a), (i + 1, b)):
            if solved[k] and entry["semi_aperture"] > limit:
                warnings.warn(f"{r.source}: surface {zsurfs[k].number} DIAM: solved semi-"
                              f"aperture {entry['semi_aperture']:.4g} mm reduced to "
                              f"{limit:.4g} mm so that surfaces {zsurfs[i].number} and "
                              f"{zsurfs[i + 1].number} do not cross", ZmxWarning, stacklevel=3)
                entry["semi_aperture"] = limit


def _stem(source: str) -> str:
    name = source.replace("\\", "/").rsplit("/", 1)[-1]
    return name[:-4] if name.lower().endswith(".zmx") else name
