"""What a lens's polynomials depend on: its optical content, as a stable key.

Takes a Lens; returns a JSON-able description of everything that determines its ray
transfer (surfaces' radii, thicknesses, semi-apertures and stop, each medium's dispersion
formula and parameters, the sensor plane and size, the entrance radius, the field and the
object distance) and a digest of it. Names, descriptions, file names and coatings are left
out: renaming or describing a lens, or changing a coating (which changes transmission, not
rays), keeps the key, so caches keyed by it rebuild nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

from .glass import Medium
from .model import Lens

__all__ = ["optical_content", "optical_key"]

_NOT_OPTICAL = {"name", "source"}


def _medium(m: Medium) -> list:
    values = [getattr(m, f.name) for f in dataclasses.fields(m) if f.name not in _NOT_OPTICAL]
    if type(m).__name__ == "ConstantMedium" and m.is_air:
        return ["air"]
    return [type(m).__name__, *(list(v) if isinstance(v, tuple) else v for v in values)]


def optical_content(lens: Lens) -> dict:
    """The optical content of ``lens`` (see the module docstring)."""
    return {
        "surfaces": [[s.radius if s.radius != float("inf") else "inf", s.thickness,
                      s.semi_aperture, s.is_stop, _medium(s.medium)] for s in lens.surfaces],
        "sensor": [lens.sensor.width_mm, lens.sensor.width_px, lens.sensor.height_px,
                   lens.sensor_z],
        "entrance_radius": lens.entrance_radius, "field_angle_deg": lens.field_angle_deg,
        "object_distance": "inf" if lens.object_distance == float("inf")
        else lens.object_distance,
    }


def optical_key(lens: Lens) -> str:
    """A sha256 digest of :func:`optical_content`."""
    text = json.dumps(optical_content(lens), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()
