"""Writers of lens prescriptions: flaregen's TOML lens format and a minimal sequential .zmx.

- :func:`spec_to_toml` takes a lens spec dictionary (what
  :func:`~flaregen.lens.spec.lens_from_dict` accepts, e.g. from
  :func:`~flaregen.lens.formats.zmx.parse_zmx`) and returns TOML text that reads back
  (``tomllib`` + ``lens_from_dict``) to the same :class:`~flaregen.lens.model.Lens`.
- :func:`zmx_to_toml` is ``flaregen convert``: a .zmx file's bytes in, validated TOML out.
- :func:`lens_to_spec` turns a validated :class:`Lens` back into such a dictionary.
- :func:`lens_to_zmx` writes a :class:`Lens` as a sequential Zemax file (UTF-8 text) that
  :func:`~flaregen.lens.formats.zmx.parse_zmx` reads back to the same radii, thicknesses,
  semi-apertures (fixed DIAMs), media and entrance radius (ENPD).

Floats are written with ``repr`` (shortest round-tripping form), lengths in mm.
"""

from __future__ import annotations

import json
import math
from typing import Any

from ...errors import LensSpecError
from ..coating import Coating
from ..glass import CauchyGlass, ConstantMedium, Medium, SellmeierGlass, catalogue
from ..model import Lens
from ..spec import lens_from_dict
from .zmx import entrance_pupil_z, parse_zmx

__all__ = ["lens_to_spec", "lens_to_zmx", "spec_to_toml", "zmx_to_toml"]

_TOP_ORDER = ("name", "description", "object_distance", "entrance_radius", "field_angle",
              "coating")


def _float(value: float) -> str:
    value = float(value)
    if math.isnan(value):
        raise LensSpecError("cannot write NaN to a lens file")
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(value)


def _toml_value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _float(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Medium):
        return _toml_value(_medium_spec(value, where), where)
    if isinstance(value, Coating):
        return _toml_value(_coating_spec(value), where)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v, where) for v in value) + "]"
    if isinstance(value, dict):
        items = ", ".join(f"{k} = {_toml_value(v, where)}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    raise LensSpecError(f"{where}: cannot write {value!r} ({type(value).__name__}) to TOML")


def _medium_spec(medium: Medium, where: str) -> str | dict:
    """A medium as the TOML format spells it: "air", a catalogue name or {name, nd, vd}."""
    if medium.is_air:
        return "air"
    if isinstance(medium, CauchyGlass):
        return {"name": medium.name, "nd": medium.nd, "vd": medium.vd}
    if isinstance(medium, SellmeierGlass) and catalogue().get(medium.name.upper()) == medium:
        return medium.name
    if isinstance(medium, ConstantMedium):
        raise LensSpecError(f"{where}: medium {medium.name!r} has one index at every "
                            "wavelength, which the TOML format cannot express; give it as "
                            "{nd, vd}")
    # a vendor glass: written by name (it loads where the vendor catalogue is installed)
    return medium.name


def _coating_spec(coating) -> str | dict:
    if coating is None:
        return "none"
    if coating == Coating():
        return "MgF2"
    if not isinstance(coating, Coating):  # a film stack
        return {"layers": [list(layer) for layer in coating.layers]}
    return {"n": coating.index, "wavelength": coating.design_wavelength_nm}


def spec_to_toml(spec: dict) -> str:
    """TOML text of a lens spec dictionary (media may be :class:`Medium` objects)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("surfaces"), list):
        raise LensSpecError("spec_to_toml needs a lens spec dictionary with a 'surfaces' list")
    lines = [f"{key} = {_toml_value(spec[key], f'field {key!r}')}"
             for key in _TOP_ORDER if key in spec]
    extra = sorted(set(spec) - set(_TOP_ORDER) - {"sensor", "surfaces"})
    lines += [f"{key} = {_toml_value(spec[key], f'field {key!r}')}" for key in extra]
    if spec.get("sensor"):
        lines += ["", "[sensor]"]
        lines += [f"{k} = {_toml_value(v, f'sensor field {k!r}')}"
                  for k, v in spec["sensor"].items()]
    for i, surface in enumerate(spec["surfaces"]):
        lines += ["", "[[surfaces]]"]
        lines += [f"{k} = {_toml_value(v, f'surfaces[{i}] field {k!r}')}"
                  for k, v in surface.items()]
    return "\n".join(lines) + "\n"


def lens_to_spec(lens: Lens) -> dict:
    """The spec dictionary of a validated :class:`Lens`, with every derived value (entrance
    radius, field angle, sensor distance, per-surface coatings) written out explicitly."""
    surfaces = []
    for s in lens.surfaces:
        entry: dict = {"radius": s.radius, "thickness": s.thickness, "medium": s.medium,
                       "semi_aperture": s.semi_aperture}
        if s.is_stop:
            entry["stop"] = True
        entry["coating"] = _coating_spec(s.coating)
        surfaces.append(entry)
    sensor = {"width": lens.sensor.width_mm,
              "resolution": [lens.sensor.width_px, lens.sensor.height_px],
              "distance": lens.sensor_z - lens.vertex_z[-1]}
    return {"name": lens.name, "description": lens.description,
            "object_distance": lens.object_distance, "entrance_radius": lens.entrance_radius,
            "field_angle": lens.field_angle_deg, "coating": "none", "sensor": sensor,
            "surfaces": surfaces}


def _zmx_glass(medium: Medium) -> str | None:
    """The GLAS line (without the keyword) for a medium; None for air."""
    if medium.is_air:
        return None
    name = medium.name.replace(" ", "_") or "___BLANK"
    if isinstance(medium, CauchyGlass):
        return f"{name} 1 0 {_float(medium.nd)} {_float(medium.vd)} 0 0 0 0 0 0"
    if isinstance(medium, ConstantMedium):
        return f"{name} 1 0 {_float(medium.n)} 0 0 0 0 0 0 0"
    nd = getattr(medium, "nd", None)
    vd = getattr(medium, "vd", None)
    return f"{name} 0 0 {_float(nd or 0.0)} {_float(vd or 0.0)} 0 0 0 0 0 0"


def _zmx_surface(number: int, curv: float, disz: float, diam: float, *, fixed: bool,
                 glass: str | None = None, stop: bool = False, coat: str | None = None
                 ) -> list[str]:
    lines = [f"SURF {number}"]
    if stop:
        lines.append("  STOP")
    lines += ["  TYPE STANDARD", f"  CURV {_float(curv)} 0 0 0 0 \"\""]
    if coat:
        lines.append(f"  COAT {coat}")
    if glass:
        lines.append(f"  GLAS {glass}")
    lines.append("  DISZ " + ("INFINITY" if math.isinf(disz) else _float(disz)))
    lines.append(f"  DIAM {_float(diam)} {1 if fixed else 0} 0 0 1 \"\"")
    return lines


def _pupil_radius(lens: Lens) -> float:
    """The entrance pupil radius whose beam fills the lens's entrance disc on z = 0."""
    if math.isinf(lens.object_distance):
        return lens.entrance_radius
    z_ep = entrance_pupil_z([s.curvature for s in lens.surfaces],
                            [s.thickness for s in lens.surfaces], list(lens.indices(550.0)),
                            lens.stop_index)
    d = lens.object_distance
    return lens.entrance_radius * (d + z_ep) / d


def lens_to_zmx(lens: Lens) -> str:
    """A minimal sequential .zmx (UTF-8 text, lens unit mm) of ``lens``.

    Written: NAME, UNIT MM, ENPD (the pupil diameter whose beam fills the entrance disc), one
    field at the field angle, GCAT, the object (DISZ = object distance), one STANDARD surface
    per lens surface with CURV, GLAS (catalogue and vendor glasses by name with their nd / vd;
    Cauchy and constant-index media as model glasses, solve 1), DISZ (the last one nominal), a
    fixed DIAM (solve 1), STOP and COAT MGF2, and the image surface. Not written: a coating
    other than flaregen's MgF2, and a sensor distance other than the paraxial focus.
    """
    makers = sorted({getattr(s.medium, "maker", "") or "schott" for s in lens.surfaces
                     if not s.medium.is_air and not isinstance(s.medium, CauchyGlass)})
    lines = ["VERS 140404 0 0", "MODE SEQ", f"NAME {lens.name}",
             "UNIT MM X W X CM MR CPMM", f"ENPD {_float(2.0 * _pupil_radius(lens))}",
             "FTYP 0 0 2 1 0 0 0", "XFLN 0 0", f"YFLN 0 {_float(lens.field_angle_deg)}",
             "WAVM 1 0.55 1", "PWAV 1"]
    if makers:
        lines.append("GCAT " + " ".join(m.upper() for m in makers))
    lines += _zmx_surface(0, 0.0, lens.object_distance, 0.0, fixed=False)
    for i, s in enumerate(lens.surfaces, start=1):
        coat = "MGF2" if s.coating == Coating() else None
        lines += _zmx_surface(i, s.curvature, s.thickness, s.semi_aperture, fixed=True,
                              glass=_zmx_glass(s.medium), stop=s.is_stop, coat=coat)
    lines += _zmx_surface(len(lens.surfaces) + 1, 0.0, 0.0, lens.sensor.half_diagonal_mm,
                          fixed=False)
    return "\n".join(lines) + "\n"


def zmx_to_toml(data: bytes | str, source: str, *, sensor_from_file: bool = False) -> str:
    """TOML text of a .zmx file (its raw bytes, any encoding), validated on the way.

    Raises LensSpecError / GlassError (naming ``source``) if the file cannot be read or the
    lens it describes is invalid; ZmxWarning for what is read approximately.
    """
    spec = parse_zmx(data, source, sensor_from_file=sensor_from_file)
    lens_from_dict(spec, source)
    return spec_to_toml(spec)
