"""Lens specs in, validated :class:`~flaregen.lens.model.Lens` out.

Reads the TOML lens format (documented in ``flaregen/lens/library/README.md``), Hanika's
``.fx`` text format (via :mod:`flaregen.lens.fx`), a bundled lens by name, or a plain
dictionary. Every problem raises :class:`~flaregen.errors.LensSpecError` (or ``GlassError``)
with the file, the surface and the field, the bad value and what is accepted.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import GlassError, LensSpecError
from . import paraxial
from .coating import parse_coating
from .glass import resolve_medium
from .model import Lens, Sensor, Surface

__all__ = ["bundled_lenses", "lens_from_dict", "load_lens"]

DESIGN_WAVELENGTH_NM = 550.0

_TOP_KEYS = {"name", "description", "object_distance", "entrance_radius", "field_angle",
             "coating", "sensor", "surfaces"}
_SURFACE_KEYS = {"radius", "thickness", "medium", "semi_aperture", "stop", "coating"}
_SENSOR_KEYS = {"width", "resolution", "distance"}


class _Where:
    """Builds error messages that say where in the input the problem is."""

    def __init__(self, source: str):
        self.source = source

    def error(self, where: str, message: str) -> LensSpecError:
        return LensSpecError(f"{self.source}: {where}: {message}")


def _number(value: Any, where: _Where, field: str, *, allow_inf: bool = False) -> float:
    if isinstance(value, str) and value.strip().lower() in ("inf", "infinity", "flat"):
        value = math.inf
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise where.error(field, f"{value!r} is not a number")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise where.error(field, f"{value!r} must be a finite number")
    return value


def _check_keys(table: dict, accepted: set[str], where: _Where, field: str) -> None:
    unknown = sorted(set(table) - accepted)
    if unknown:
        raise where.error(field, f"unknown key(s) {', '.join(unknown)}; accepted: "
                                 f"{', '.join(sorted(accepted))}")


def _surface(entry: Any, i: int, where: _Where, default_coating) -> Surface:
    label = f"surfaces[{i}] (surface {i + 1})"
    if not isinstance(entry, dict):
        raise where.error(label, f"must be a table, got {entry!r}")
    _check_keys(entry, _SURFACE_KEYS, where, label)
    for key in ("radius", "thickness", "medium", "semi_aperture"):
        if key not in entry:
            raise where.error(label, f"missing required field '{key}'")
    radius = _number(entry["radius"], where, f"{label} field 'radius'", allow_inf=True)
    if radius == 0.0:
        radius = math.inf
    thickness = _number(entry["thickness"], where, f"{label} field 'thickness'")
    if thickness < 0.0:
        raise where.error(f"{label} field 'thickness'", f"{thickness} must be >= 0 mm")
    sa = _number(entry["semi_aperture"], where, f"{label} field 'semi_aperture'")
    if sa <= 0.0:
        raise where.error(f"{label} field 'semi_aperture'", f"{sa} must be > 0 mm")
    if sa > abs(radius):
        raise where.error(f"{label} field 'semi_aperture'",
                          f"{sa} mm is larger than |radius| = {abs(radius)} mm; a spherical "
                          "surface cannot be wider than its radius")
    try:
        medium = resolve_medium(entry["medium"])
    except GlassError as exc:
        raise GlassError(f"{where.source}: {label} field 'medium': {exc}") from None
    stop = entry.get("stop", False)
    if not isinstance(stop, bool):
        raise where.error(f"{label} field 'stop'", f"{stop!r} must be true or false")
    try:
        coating = parse_coating(entry["coating"]) if "coating" in entry else default_coating
    except LensSpecError as exc:
        raise where.error(f"{label} field 'coating'", str(exc)) from None
    return Surface(radius=radius, thickness=thickness, medium=medium, semi_aperture=sa,
                   is_stop=stop, coating=coating)


def _sensor(table: Any, where: _Where) -> tuple[Sensor, float | None]:
    if table is None:
        return Sensor(), None
    if not isinstance(table, dict):
        raise where.error("sensor", f"must be a table, got {table!r}")
    _check_keys(table, _SENSOR_KEYS, where, "sensor")
    width = _number(table.get("width", 36.0), where, "sensor field 'width'")
    if width <= 0.0:
        raise where.error("sensor field 'width'", f"{width} must be > 0 mm")
    res = table.get("resolution", [1920, 1080])
    if (not isinstance(res, list) or len(res) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in res)):
        raise where.error("sensor field 'resolution'",
                          f"{res!r} must be [width_px, height_px], two positive integers")
    distance = None
    if "distance" in table:
        distance = _number(table["distance"], where, "sensor field 'distance'")
        if distance <= 0.0:
            raise where.error("sensor field 'distance'", f"{distance} must be > 0 mm")
    return Sensor(width_mm=width, width_px=res[0], height_px=res[1]), distance


def lens_from_dict(data: dict, source: str = "<dict>") -> Lens:
    """Validate a lens spec (the TOML structure as a dictionary) and build the :class:`Lens`."""
    where = _Where(source)
    if not isinstance(data, dict):
        raise where.error("top level", "a lens spec must be a table")
    _check_keys(data, _TOP_KEYS, where, "top level")
    try:
        default_coating = parse_coating(data.get("coating"))
    except LensSpecError as exc:
        raise where.error("field 'coating'", str(exc)) from None
    entries = data.get("surfaces")
    if not isinstance(entries, list) or not entries:
        raise where.error("surfaces", "a lens needs at least one [[surfaces]] entry")
    surfaces = tuple(_surface(e, i, where, default_coating) for i, e in enumerate(entries))
    stops = [i for i, s in enumerate(surfaces) if s.is_stop]
    if len(stops) > 1:
        raise where.error("surfaces", f"more than one stop (surfaces {stops}); at most one")
    if not surfaces[-1].medium.is_air:
        raise where.error(f"surfaces[{len(surfaces) - 1}] field 'medium'",
                          "the last surface must exit into air")
    sensor, sensor_distance = _sensor(data.get("sensor"), where)
    object_distance = _number(data.get("object_distance", math.inf), where,
                              "field 'object_distance'", allow_inf=True)
    if object_distance <= 0.0:
        raise where.error("field 'object_distance'", f"{object_distance} must be > 0 mm or inf")

    curv = [s.curvature for s in surfaces]
    thick = [s.thickness for s in surfaces]
    indices = [1.0] + [float(s.medium.index(DESIGN_WAVELENGTH_NM)) for s in surfaces]
    efl, _ = paraxial.efl_and_bfl(curv, thick, indices)
    if sensor_distance is None:
        sensor_distance = paraxial.image_distance(curv, thick, indices, object_distance)
        if not math.isfinite(sensor_distance) or sensor_distance <= 0.0:
            raise where.error("sensor", f"the paraxial image lies at {sensor_distance:.4g} mm "
                                        "from the last vertex (not a real image); give "
                                        "sensor.distance")
    sensor_z = sum(thick[:-1]) + sensor_distance

    if "entrance_radius" in data:
        entrance = _number(data["entrance_radius"], where, "field 'entrance_radius'")
        if entrance <= 0.0:
            raise where.error("field 'entrance_radius'", f"{entrance} must be > 0 mm")
    elif stops:
        entrance = min(surfaces[0].semi_aperture, paraxial.entrance_pupil_radius(
            curv, thick, indices, stops[0], surfaces[stops[0]].semi_aperture, object_distance))
    else:
        entrance = surfaces[0].semi_aperture
    if "field_angle" in data:
        field = _number(data["field_angle"], where, "field 'field_angle'")
        if not 0.0 < field < 60.0:
            raise where.error("field 'field_angle'", f"{field} deg must lie in (0, 60)")
    elif math.isfinite(efl) and efl != 0.0:
        field = math.degrees(math.atan(sensor.half_diagonal_mm / abs(efl)))
    else:
        raise where.error("field 'field_angle'", "the lens is afocal (infinite EFL), so the "
                          "field cannot be derived from the sensor; give field_angle in deg")
    name = data.get("name", Path(source).stem if source != "<dict>" else "lens")
    return Lens(name=str(name), surfaces=surfaces, sensor=sensor, sensor_z=float(sensor_z),
                entrance_radius=float(entrance), field_angle_deg=float(field),
                object_distance=object_distance, efl=float(efl),
                description=str(data.get("description", "")), source=source)


def _library():
    return resources.files("flaregen.lens").joinpath("library")


def bundled_lenses() -> dict[str, str]:
    """Names of the bundled lenses and their descriptions."""
    out = {}
    for entry in sorted(_library().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text("utf-8"))
            out[entry.name[:-5]] = data.get("description", "")
    return out


def _read_toml(text: str, source: str) -> Lens:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LensSpecError(f"{source}: not valid TOML: {exc}") from None
    return lens_from_dict(data, source)


def load_lens(name_or_path: str | Path | Lens) -> Lens:
    """Load a lens: a bundled name (``flaregen lenses``), a ``.toml`` file or a ``.fx`` file."""
    if isinstance(name_or_path, Lens):
        return name_or_path
    text_name = str(name_or_path)
    bundled = _library().joinpath(f"{text_name}.toml")
    if "/" not in text_name and not text_name.endswith((".toml", ".fx")) and bundled.is_file():
        return _read_toml(bundled.read_text("utf-8"), f"{text_name} (bundled)")
    path = Path(text_name)
    if not path.exists():
        names = ", ".join(bundled_lenses())
        raise LensSpecError(f"{text_name}: no such file, and not a bundled lens ({names})")
    try:
        text = path.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LensSpecError(f"{path}: cannot read: {exc}") from None
    if path.suffix.lower() == ".fx":
        from .fx import parse_fx
        return lens_from_dict(parse_fx(text, str(path)), str(path))
    return _read_toml(text, str(path))
