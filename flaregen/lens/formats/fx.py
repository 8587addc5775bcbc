"""Reader of Hanika's ``.fx`` lens text format (hanatos/lensoptics, lentil's lens database).

Takes the file's text; returns the lens spec dictionary that
:func:`flaregen.lens.spec.lens_from_dict` validates. The grammar, one surface per line from the
object side to the sensor::

    radius  thickness[/mid[/long]]  material  [ior abbe]  housing_radius  [#!aspheric=...]

- ``material`` is the medium after the surface: ``air`` and ``iris`` take no ior/abbe columns
  (``iris`` is the aperture stop, a flat in the previous medium); any other word is a label
  followed by n_d and V_d. A label that names a catalogue glass whose n_d agrees with the line
  uses the catalogue's Sellmeier data; otherwise the Cauchy model from (n_d, V_d) (V_d = 0:
  no dispersion). The accepted ranges are those of the TOML reader: 1 <= n_d <= 3 and
  V_d = 0 or 5 <= V_d <= 120.
- ``housing_radius`` is the clear semi-aperture; zoom thicknesses ``a/b/c`` use the first.
- ``#`` and ``//`` lines are comments; ``#!scale f`` (f > 0) scales lengths on the following
  lines.
  Other ``#!`` directives (``#!aspheric=`` included) are warned about and ignored.
- The last line's thickness (the format's sensor distance) is kept as nominal; flaregen puts
  the sensor at the paraxial focus as for every lens.
"""

from __future__ import annotations

import math
import warnings

from ...errors import LensSpecError
from ..glass import ND_RANGE, VD_RANGE, CauchyGlass, ConstantMedium, catalogue

__all__ = ["FxWarning", "parse_fx"]

CATALOGUE_ND_TOLERANCE = 2e-3


class FxWarning(UserWarning):
    """Something in a .fx file that flaregen reads but does not model."""


def _float(token: str, source: str, lineno: int, what: str, scale: float = 1.0) -> float:
    """``token`` as a finite number times ``scale``; the error names the line and the token."""
    try:
        value = float(token)
    except ValueError:
        raise LensSpecError(f"{source}: line {lineno}: {what} {token[:40]!r} is not a "
                            "number") from None
    if not math.isfinite(value):
        raise LensSpecError(f"{source}: line {lineno}: {what} {token[:40]!r} must be finite")
    if not math.isfinite(value * scale):
        raise LensSpecError(f"{source}: line {lineno}: {what} {token[:40]!r} times the "
                            f"#!scale factor {scale:g} is not a finite number")
    return value * scale


def _scale(token: str, source: str, lineno: int) -> float:
    """The factor of a ``#!scale`` line: a finite number > 0."""
    scale = _float(token, source, lineno, "#!scale factor")
    if scale <= 0.0:
        raise LensSpecError(f"{source}: line {lineno}: #!scale factor {scale:g} must be > 0")
    return scale


def _glass_numbers(tokens: list[str], source: str, lineno: int) -> tuple[float, float]:
    """(n_d, V_d) of a glass line, within the TOML reader's ranges (V_d = 0: no dispersion)."""
    ior = _float(tokens[3], source, lineno, "ior")
    abbe = _float(tokens[4], source, lineno, "abbe")
    if not ND_RANGE[0] <= ior <= ND_RANGE[1]:
        raise LensSpecError(f"{source}: line {lineno}: ior {ior:g} is outside the accepted "
                            f"range {ND_RANGE[0]:g}-{ND_RANGE[1]:g}")
    if abbe != 0.0 and not VD_RANGE[0] <= abbe <= VD_RANGE[1]:
        raise LensSpecError(f"{source}: line {lineno}: abbe {abbe:g} is outside the accepted "
                            f"range: 0 (no dispersion) or {VD_RANGE[0]:g}-{VD_RANGE[1]:g}")
    return ior, abbe


def _medium(label: str, ior: float, abbe: float):
    glass = catalogue().get(label.upper())
    if glass is not None and glass.nd is not None and abs(glass.nd - ior) < CATALOGUE_ND_TOLERANCE:
        return glass
    if abbe == 0.0:
        return ConstantMedium(name=f"n{ior:g}", n=ior)
    return CauchyGlass(name=label if glass is None else f"{label}(nd{ior:g})", nd=ior, vd=abbe)


def parse_fx(text: str, source: str = "<fx>") -> dict:
    """Parse ``.fx`` text into a lens spec dictionary (see the module docstring)."""
    scale = 1.0
    surfaces: list[dict] = []
    previous_medium = "air"
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("//"):
            continue
        if line.startswith("#!scale"):
            scale = _scale(line[len("#!scale"):].strip(), source, lineno)
            continue
        if line.startswith("#!"):
            warnings.warn(f"{source}: line {lineno}: directive {line.split()[0][:40]!r} is not "
                          "supported and was ignored", FxWarning, stacklevel=2)
            continue
        if line.startswith("#"):
            continue
        data, _, comment = line.partition("#")
        if comment.startswith("!"):
            warnings.warn(f"{source}: line {lineno}: directive '#{comment.split()[0][:40]}' is not "
                          "supported (the surface is read as spherical)", FxWarning, stacklevel=2)
        tokens = data.split()
        if len(tokens) < 4:
            raise LensSpecError(f"{source}: line {lineno}: expected 'radius thickness material "
                                f"[ior abbe] housing_radius', got {line[:80]!r}")
        radius = _float(tokens[0], source, lineno, "radius", scale)
        thick_tokens = tokens[1].split("/")
        if len(thick_tokens) > 1:
            warnings.warn(f"{source}: line {lineno}: zoom thicknesses {tokens[1][:40]!r}; "
                          "using the first", FxWarning, stacklevel=2)
        thickness = _float(thick_tokens[0], source, lineno, "thickness", scale)
        material = tokens[2]
        if material.lower().startswith("cx_"):
            raise LensSpecError(f"{source}: line {lineno}: anamorphic (cx_) surfaces are not "
                                "supported; flaregen models rotationally symmetric lenses")
        surface: dict = {"radius": radius, "thickness": thickness}
        kind = material.lower()
        if kind in ("air", "iris"):
            housing_token = tokens[3]
            medium = "air" if kind == "air" else previous_medium
            if kind == "iris":
                surface["radius"] = math.inf
                surface["stop"] = True
        else:
            if len(tokens) < 6:
                raise LensSpecError(f"{source}: line {lineno}: material {material[:40]!r} needs "
                                    f"ior, abbe and housing radius columns, got {line[:80]!r}")
            ior, abbe = _glass_numbers(tokens, source, lineno)
            medium = _medium(material, ior, abbe)
            housing_token = tokens[5]
        surface["semi_aperture"] = _float(housing_token, source, lineno, "housing radius", scale)
        surface["medium"] = medium
        previous_medium = medium
        surfaces.append(surface)
    if not surfaces:
        raise LensSpecError(f"{source}: no surface lines found")
    name = source.rsplit("/", 1)[-1].removesuffix(".fx")
    return {"name": name, "description": f"read from {source}", "surfaces": surfaces}
