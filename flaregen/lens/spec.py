"""A lens spec dictionary in, a validated :class:`~flaregen.lens.model.Lens` out.

The spec is what the lens formats (:mod:`flaregen.lens.formats`: TOML, ``.fx``, ``.zmx``, lens
databases) read a file into, and what the TOML format writes (documented in
``docs/src/reference/lens-format.md``). Every problem raises
:class:`~flaregen.errors.LensSpecError` (or ``GlassError``) with the source, the surface and
the field, the bad value and what is accepted.

Fields: numbers are ints or floats (not booleans) and finite (a radius
may be ``inf``); lengths lie within :data:`MIN_LENGTH_MM` - :data:`MAX_LENGTH_MM` (a
thickness may be 0); a lens has at most
:data:`MAX_SURFACES` surfaces. The built lens then goes through the physics checks of
:mod:`flaregen.lens.validate`. ``lenient=True`` (see :func:`lens_from_dict`) clamps the small
inconsistencies of real lens databases with a :class:`LensWarning` instead of failing.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GlassError, LensSpecError
from . import paraxial, validate
from .coating import parse_coating
from .glass import show_value
from .media import resolve_medium
from .model import Lens, Sensor, Surface
from .validate import LensWarning, surface_label

__all__ = ["MAX_LENGTH_MM", "MAX_SURFACES", "MIN_LENGTH_MM", "LensWarning", "lens_from_dict"]

DESIGN_WAVELENGTH_NM = 550.0
MAX_LENGTH_MM = 1e6
MIN_LENGTH_MM = 1e-6
MAX_SURFACES = 500
MAX_RESOLUTION_PX = 1 << 16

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
        raise where.error(field, f"{show_value(value)} is not a number")
    try:
        value = float(value)
    except OverflowError:
        raise where.error(field, f"{show_value(value)} is too large for a float") from None
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise where.error(field, f"{value!r} must be a finite number")
    return value


def _length(value: Any, where: _Where, field: str, *, zero_ok: bool = False) -> float:
    """A finite length in mm, at most MAX_LENGTH_MM, and at least MIN_LENGTH_MM (or >= 0 with
    ``zero_ok``)."""
    length = _number(value, where, field)
    if length < 0.0 or (length == 0.0 and not zero_ok):
        raise where.error(field, f"{length} must be {'>=' if zero_ok else '>'} 0 mm")
    if 0.0 < length < MIN_LENGTH_MM and not zero_ok:
        raise where.error(field, f"{length:g} mm is smaller than the accepted "
                                 f"{MIN_LENGTH_MM:g} mm")
    if length > MAX_LENGTH_MM:
        raise where.error(field, f"{length:g} mm is larger than the accepted "
                                 f"{MAX_LENGTH_MM:g} mm")
    return length


def _check_keys(table: dict, accepted: set[str], where: _Where, field: str) -> None:
    unknown = sorted(show_value(k) if not isinstance(k, str) else k[:60]
                     for k in set(table) - accepted)
    if unknown:
        raise where.error(field, f"unknown key(s) {', '.join(unknown)}; accepted: "
                                 f"{', '.join(sorted(accepted))}")


def _text(data: dict, key: str, default: str, where: _Where) -> str:
    value = data.get(key, default)
    if not isinstance(value, str):
        raise where.error(f"field {key!r}", f"{show_value(value)} must be a string")
    return value


def _semi_aperture(entry: dict, radius: float, label: str, where: _Where,
                   lenient: bool) -> float:
    """The clear radius: > 0 and at most |radius| (lenient mode clamps it to |radius|)."""
    field = f"{label} field 'semi_aperture'"
    sa = _length(entry["semi_aperture"], where, field)
    if sa <= abs(radius):
        return sa
    message = (f"{sa} mm is larger than |radius| = {abs(radius)} mm; a spherical surface "
               "cannot be wider than its radius")
    if not lenient:
        raise where.error(field, message)
    if abs(radius) < (1.0 - validate.LENIENT_MAX_SHRINK) * sa:
        raise where.error(field, f"{message}; clamping it is more than lenient mode's "
                                 f"{validate.LENIENT_MAX_SHRINK:.0%} reduction")
    warnings.warn(f"{where.source}: {field}: {sa:g} mm is larger than |radius| = "
                  f"{abs(radius):g} mm; lenient mode clamped it to {abs(radius):g} mm",
                  LensWarning, stacklevel=4)
    return abs(radius)


def _surface(entry: Any, i: int, where: _Where, default_coating, lenient: bool) -> Surface:
    label = surface_label(i)
    if not isinstance(entry, dict):
        raise where.error(label, f"must be a table, got {show_value(entry)}")
    _check_keys(entry, _SURFACE_KEYS, where, label)
    for key in ("radius", "thickness", "medium", "semi_aperture"):
        if key not in entry:
            raise where.error(label, f"missing required field '{key}'")
    radius = _number(entry["radius"], where, f"{label} field 'radius'", allow_inf=True)
    if radius == 0.0:
        radius = math.inf
    thickness = _length(entry["thickness"], where, f"{label} field 'thickness'", zero_ok=True)
    sa = _semi_aperture(entry, radius, label, where, lenient)
    try:
        medium = resolve_medium(entry["medium"])
    except GlassError as exc:
        raise GlassError(f"{where.source}: {label} field 'medium': {exc}") from None
    stop = entry.get("stop", False)
    if not isinstance(stop, bool):
        raise where.error(f"{label} field 'stop'", f"{show_value(stop)} must be true or false")
    try:
        coating = parse_coating(entry["coating"]) if "coating" in entry else default_coating
    except LensSpecError as exc:
        raise where.error(f"{label} field 'coating'", str(exc)) from None
    return Surface(radius=radius, thickness=thickness, medium=medium, semi_aperture=sa,
                   is_stop=stop, coating=coating)


def _resolution(res: Any, where: _Where) -> tuple[int, int]:
    if (not isinstance(res, list) or len(res) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool)
                       and 0 < v <= MAX_RESOLUTION_PX for v in res)):
        raise where.error("sensor field 'resolution'",
                          f"{show_value(res)} must be [width_px, height_px], two integers in "
                          f"1-{MAX_RESOLUTION_PX}")
    return res[0], res[1]


def _sensor(table: Any, where: _Where) -> tuple[Sensor, float | None]:
    if table is None:
        return Sensor(), None
    if not isinstance(table, dict):
        raise where.error("sensor", f"must be a table, got {show_value(table)}")
    _check_keys(table, _SENSOR_KEYS, where, "sensor")
    width = _length(table.get("width", 36.0), where, "sensor field 'width'")
    width_px, height_px = _resolution(table.get("resolution", [1920, 1080]), where)
    distance = None
    if "distance" in table:
        distance = _length(table["distance"], where, "sensor field 'distance'")
    return Sensor(width_mm=width, width_px=width_px, height_px=height_px), distance


def _surfaces(data: dict, where: _Where, lenient: bool) -> tuple[Surface, ...]:
    """Parse and check the ``surfaces`` list: the per-surface fields, the stop, the last medium
    and the lens physics of :func:`flaregen.lens.validate.check_surfaces`."""
    try:
        default_coating = parse_coating(data.get("coating"))
    except LensSpecError as exc:
        raise where.error("field 'coating'", str(exc)) from None
    entries = data.get("surfaces")
    if not isinstance(entries, list) or not entries:
        raise where.error("surfaces", "a lens needs at least one [[surfaces]] entry")
    if len(entries) > MAX_SURFACES:
        raise where.error("surfaces", f"{len(entries)} surfaces; at most {MAX_SURFACES}")
    surfaces = tuple(_surface(e, i, where, default_coating, lenient)
                     for i, e in enumerate(entries))
    stops = [i for i, s in enumerate(surfaces) if s.is_stop]
    if len(stops) > 1:
        raise where.error("surfaces", f"more than one stop (surfaces {stops}); at most one")
    if not surfaces[-1].medium.is_air:
        raise where.error(f"{surface_label(len(surfaces) - 1)} field 'medium'",
                          "the last surface must exit into air")
    return validate.check_surfaces(surfaces, where.source, lenient=lenient)


def _entrance(data: dict, surfaces, curv, thick, indices, object_distance, where) -> float:
    if "entrance_radius" in data:
        return _length(data["entrance_radius"], where, "field 'entrance_radius'")
    stop = next((i for i, s in enumerate(surfaces) if s.is_stop), None)
    if stop is None:
        return surfaces[0].semi_aperture
    pupil = paraxial.entrance_pupil_radius(curv, thick, indices, stop,
                                           surfaces[stop].semi_aperture, object_distance)
    return min(surfaces[0].semi_aperture, float(pupil)) if math.isfinite(pupil) else \
        surfaces[0].semi_aperture


def _field(data: dict, efl: float, sensor: Sensor, where: _Where) -> float:
    """The half-diagonal field angle (deg): ``field_angle`` or derived from sensor and EFL."""
    if "field_angle" in data:
        field = _number(data["field_angle"], where, "field 'field_angle'")
        if not 0.0 < field < 60.0:
            raise where.error("field 'field_angle'", f"{field} deg must lie in (0, 60)")
        return field
    if math.isfinite(efl) and efl != 0.0:
        return math.degrees(math.atan(sensor.half_diagonal_mm / abs(efl)))
    raise where.error("field 'field_angle'", "the lens is afocal (infinite EFL), so the "
                      "field cannot be derived from the sensor; give field_angle in deg")


def lens_from_dict(data: dict, source: str = "<dict>", *, lenient: bool = False) -> Lens:
    """Validate a lens spec (the TOML structure as a dictionary) and build the :class:`Lens`.

    Strict by default: any malformed field or physically impossible lens (overlapping
    surfaces, zero-thickness glass, wild dispersion, a sensor in front of the last vertex, a
    field angle of 85 deg or more, see :mod:`flaregen.lens.validate`) raises
    :class:`~flaregen.errors.LensSpecError` or ``GlassError``, naming the source, the surface
    and field and the bad value.

    With ``lenient=True`` the small inconsistencies of real lens databases are clamped
    instead, each with a :class:`LensWarning` naming the surface and the old and new values:
    a semi-aperture larger than ``|radius|`` becomes ``|radius|``, and semi-apertures whose
    edge thickness is negative shrink (by at most 25 %) until it is zero. Everything else is
    an error in both modes, and a lenient lens is one that strict mode accepts.
    """
    where = _Where(source)
    if not isinstance(data, dict):
        raise where.error("top level", "a lens spec must be a table")
    _check_keys(data, _TOP_KEYS, where, "top level")
    surfaces = _surfaces(data, where, lenient)
    sensor, sensor_distance = _sensor(data.get("sensor"), where)
    object_distance = _number(data.get("object_distance", math.inf), where,
                              "field 'object_distance'", allow_inf=True)
    if object_distance <= 0.0:
        raise where.error("field 'object_distance'", f"{object_distance} must be > 0 mm or inf")

    curv = [s.curvature for s in surfaces]
    thick = [s.thickness for s in surfaces]
    indices = [1.0] + [float(s.medium.index(DESIGN_WAVELENGTH_NM)) for s in surfaces]
    with np.errstate(all="ignore"):
        efl, _ = paraxial.efl_and_bfl(curv, thick, indices)
        if sensor_distance is None:
            sensor_distance = float(paraxial.image_distance(curv, thick, indices,
                                                            object_distance))
            if not (math.isfinite(sensor_distance) and 0.0 < sensor_distance <= MAX_LENGTH_MM):
                raise where.error("sensor", f"the paraxial image lies at {sensor_distance:.4g} "
                                            "mm from the last vertex (not a real image within "
                                            f"{MAX_LENGTH_MM:g} mm); give sensor.distance")
        entrance = _entrance(data, surfaces, curv, thick, indices, object_distance, where)
    sensor_z = sum(thick[:-1]) + sensor_distance
    field = _field(data, efl, sensor, where)
    default_name = Path(source).stem if source != "<dict>" else "lens"
    lens = Lens(name=_text(data, "name", default_name, where), surfaces=surfaces,
                sensor=sensor, sensor_z=float(sensor_z), entrance_radius=float(entrance),
                field_angle_deg=float(field), object_distance=object_distance,
                efl=float(efl), description=_text(data, "description", "", where),
                source=source)
    return validate.check_lens(lens, source, field_derived="field_angle" not in data)
