"""Reader of the JSON lens database of the lentil polynomial-optics camera shader.

Takes the path or the text of a ``lenses.json``; returns one :class:`LensDbEntry` per lens:
its name, its lens spec dictionary (what :func:`~flaregen.lens.spec.lens_from_dict` accepts,
already validated by it) or ``None``, and the error message if the lens could not be read.
A bad lens never stops the others from loading; a file that is not such a database raises
:class:`~flaregen.errors.LensSpecError`.

The format, as found in zpelgrims/lentil ``polynomial-optics/database/lenses.json`` and its
reader ``polynomial-optics/src/lenses.h`` (``lens_configuration``): a JSON object keyed by lens
id (``"1"``, ``"10"``, ...). Each lens has ``company``, ``product-name``, ``year``,
``focal-length-mm-patent``, ``focal-length-mm-raytraced``, ``fstop``, ``notes``,
``patent-number``, ``patent-location``, ``prime``, ``production-ready``, ``polynomial-optics``
and the element lists ``optical-elements-patent`` and ``optical-elements-adjusted`` (the
adjusted list is used when it is not empty, as lentil does). Each element, from the object side:

- ``radius`` (mm; 0 is flat), ``thickness`` (mm to the next element; a list
  ``[short, mid, long]`` for zooms, of which the first is used), ``housing-radius`` (the clear
  semi-aperture, mm);
- ``material``: the medium after the surface. ``air``; ``iris`` (any case: the aperture stop,
  a flat in the previous medium); or a glass label (``abbe``/``unknown`` are generic) with
  ``ior`` (n_d) and ``abbe`` (V_d). A label found in flaregen's or a vendor catalogue with a
  matching n_d uses that glass; otherwise the Cauchy model from (ior, abbe); abbe 0 or null
  means no dispersion;
- ``lens-geometry`` (``spherical``) and ``aspherical-equation`` (null): other geometries and
  aspheric terms are refused for that lens.

Assumed variants (not seen in the file, accepted for other exports): ``housing_radius`` /
``housingRadius``, ``abbe-number`` / ``vd``, ``n`` / ``nd``, and an element list under
``elements``. Lengths are used as stored unless ``focal_length`` asks for lentil's scaling
(target / raytraced focal length, else / patent focal length).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, NamedTuple

from ...errors import GlassError, LensSpecError
from ...parsing import parse_json
from ..glass import ConstantMedium
from ..spec import lens_from_dict
from ..vendor import match_glass
from .files import read_text

__all__ = ["LensDbEntry", "LensDbWarning", "read_lensdb"]

_HOUSING_KEYS = ("housing-radius", "housing_radius", "housingRadius")
_ABBE_KEYS = ("abbe", "abbe-number", "vd")
_IOR_KEYS = ("ior", "n", "nd")
_ELEMENT_LISTS = ("optical-elements-adjusted", "optical-elements-patent", "elements")
_GENERIC_LABELS = {"abbe", "unknown", "glass", ""}


class LensDbWarning(UserWarning):
    """Something in a lens database entry that flaregen reads approximately."""


class LensDbEntry(NamedTuple):
    """One lens of a database: ``spec`` is None exactly when ``error`` says why."""

    name: str
    spec: dict | None
    error: str | None


def _get(element: dict, keys: tuple[str, ...], where: str, *, required: bool = True):
    for key in keys:
        if key in element:
            return element[key]
    if required:
        raise LensSpecError(f"{where}: missing field '{keys[0]}'")
    return None


def _number(value: Any, where: str, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise LensSpecError(f"{where} field '{field}': {value!r} is not a finite number")
    return float(value)


def _thickness(value: Any, where: str, lens_name: str) -> float:
    if isinstance(value, list):
        if not value:
            raise LensSpecError(f"{where} field 'thickness': empty list")
        warnings.warn(f"{lens_name}: {where}: zoom thicknesses {value}; using the first",
                      LensDbWarning, stacklevel=4)
        value = value[0]
    return _number(value, where, "thickness")


def _glass(element: dict, label: str, where: str):
    ior = _number(_get(element, _IOR_KEYS, where), where, "ior")
    abbe = _get(element, _ABBE_KEYS, where, required=False)
    abbe = 0.0 if abbe is None else _number(abbe, where, "abbe")
    if ior == 1.0 and abbe == 0.0:
        return "air"
    if not 1.0 <= ior <= 3.0:
        raise LensSpecError(f"{where} field 'ior': {ior} outside 1-3")
    if label.lower() not in _GENERIC_LABELS:
        glass = match_glass(label, nd=ior)
        if glass is not None:
            return glass
    if abbe == 0.0:
        return ConstantMedium(name=f"n{ior:g}", n=ior)
    name = label if label.lower() not in _GENERIC_LABELS else f"nd{ior:g}/vd{abbe:g}"
    return {"name": name, "nd": ior, "vd": abbe}


def _surface(element: Any, i: int, previous, scale: float, lens_name: str) -> dict:
    where = f"element {i}"
    if not isinstance(element, dict):
        raise LensSpecError(f"{where}: must be an object, got {element!r}")
    geometry = str(element.get("lens-geometry") or "spherical").lower()
    if geometry != "spherical" or element.get("aspherical-equation") not in (None, [], 0):
        raise LensSpecError(f"{where}: lens-geometry {geometry!r} / aspherical-equation "
                            f"{element.get('aspherical-equation')!r}: only spherical elements "
                            "without aspheric terms are supported")
    radius = _number(_get(element, ("radius",), where), where, "radius") * scale
    surface = {"radius": radius,
               "thickness": _thickness(_get(element, ("thickness",), where), where,
                                       lens_name) * scale,
               "semi_aperture": _number(_get(element, _HOUSING_KEYS, where), where,
                                        "housing-radius") * scale}
    material = str(_get(element, ("material",), where))
    kind = material.lower()
    if kind == "air":
        surface["medium"] = "air"
    elif kind == "iris":
        surface.update(radius=math.inf, medium=previous, stop=True)
    else:
        surface["medium"] = _glass(element, material, where)
    return surface


def _lens_name(key: str, lens: dict) -> str:
    parts = [str(lens.get("year") or ""), str(lens.get("company") or "unknown"),
             str(lens.get("product-name") or f"lens-{key}")]
    return "-".join(p for p in parts if p)


def _elements(lens: dict) -> list:
    for key in _ELEMENT_LISTS:
        if lens.get(key):
            return lens[key]
    raise LensSpecError("no elements: expected a non-empty 'optical-elements-adjusted', "
                        "'optical-elements-patent' or 'elements' list")


def _scale(lens: dict, focal_length: float | None) -> float:
    if focal_length is None:
        return 1.0
    reference = lens.get("focal-length-mm-raytraced") or lens.get("focal-length-mm-patent")
    if not reference:
        raise LensSpecError("focal_length scaling needs focal-length-mm-raytraced or "
                            "focal-length-mm-patent")
    return focal_length / float(reference)


def _spec(key: str, lens: Any, source: str, focal_length: float | None) -> dict:
    if not isinstance(lens, dict):
        raise LensSpecError(f"must be an object, got {type(lens).__name__}")
    name = _lens_name(key, lens)
    scale = _scale(lens, focal_length)
    surfaces: list[dict] = []
    previous: Any = "air"
    for i, element in enumerate(_elements(lens)):
        surface = _surface(element, i, previous, scale, name)
        previous = surface["medium"]
        surfaces.append(surface)
    notes = " ".join(str(lens.get(k)) for k in ("notes", "patent-number") if lens.get(k))
    spec = {"name": name, "description": f"{source} lens {key}: {notes}".strip(),
            "surfaces": surfaces}
    lens_from_dict(spec, f"{source} lens {key} ({name})")
    return spec


def _load(path_or_text: str | Path) -> tuple[Any, str]:
    text = str(path_or_text)
    if isinstance(path_or_text, Path) or not text.lstrip("\ufeff \t\r\n").startswith(("{", "[")):
        path = Path(path_or_text)
        text, source = read_text(path), str(path)
    else:
        source = "<lensdb>"
    return parse_json(text, source, LensSpecError), source


def read_lensdb(path_or_text: str | Path, *, focal_length: float | None = None
                ) -> list[LensDbEntry]:
    """Read a lens database: a path (a regular file of at most 10 MiB of UTF-8), or JSON text
    (a str starting with ``{`` or ``[``).

    Returns one entry per lens in the file's order, named ``year-company-product-name`` (the
    id is appended to a repeated name); ``focal_length`` (mm) scales every lens to that focal
    length. Raises LensSpecError only when the file itself is unusable.
    """
    data, source = _load(path_or_text)
    if not isinstance(data, dict) or not data:
        raise LensSpecError(f"{source}: a lens database is a JSON object of lenses keyed by id")
    entries: list[LensDbEntry] = []
    for key, lens in data.items():
        name = _lens_name(key, lens) if isinstance(lens, dict) else f"lens-{key}"
        if any(e.name == name for e in entries):
            name = f"{name}-{key}"
        try:
            entries.append(LensDbEntry(name, _spec(key, lens, source, focal_length), None))
        except (LensSpecError, GlassError) as exc:
            message = str(exc)
            if not message.startswith(source):
                message = f"{source} lens {key} ({name}): {message}"
            entries.append(LensDbEntry(name, None, message))
    return entries
