"""Reflectance of an interface at normal incidence, bare or with a single-layer AR coating.

Takes the indices on both sides, an optional :class:`Coating` and a wavelength; returns the
power reflectance R (the transmittance is 1 - R; the film is lossless so R is the same from
either side). Bare interface: R = ((n1 - n2) / (n1 + n2))^2. Coated: a quarter-wave film of
index n_c and thickness lambda0 / (4 n_c) between the outer medium (air) and the glass, by the
thin-film (Airy) formula r = (r01 + r12 e^{-2 i delta}) / (1 + r01 r12 e^{-2 i delta}) with
delta = 2 pi n_c d / lambda.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import LensSpecError
from .glass import show_value

__all__ = ["MIXED_DESIGN_NM", "Coating", "coating_from_text", "mixed_coatings",
           "parse_coating", "reflectance"]

MGF2_INDEX = 1.38


@dataclass(frozen=True)
class Coating:
    """Single-layer quarter-wave anti-reflection film."""

    index: float = MGF2_INDEX
    design_wavelength_nm: float = 550.0

    def __post_init__(self):
        if not 1.0 < self.index < 3.0:
            raise LensSpecError(f"coating index n = {self.index} is outside the accepted "
                                "range 1 < n < 3")
        if not 200.0 <= self.design_wavelength_nm <= 2500.0:
            raise LensSpecError(f"coating wavelength {self.design_wavelength_nm} nm is outside "
                                "the accepted range 200-2500 nm")


_ACCEPTED = "'none', 'MgF2' or {n = 1.38, wavelength = 550}"


def _coating_number(spec: dict, key: str, default: float) -> float:
    """The finite number under ``key`` of a custom coating table (bools and strings refused)."""
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise LensSpecError(f"coating field {key!r}: {show_value(value)} is not a number; "
                            f"accepted: {_ACCEPTED}")
    try:
        number = float(value)
    except OverflowError:
        raise LensSpecError(f"coating field {key!r}: {show_value(value)} is too large") from None
    if not math.isfinite(number):
        raise LensSpecError(f"coating field {key!r}: {number!r} must be a finite number")
    return number


def parse_coating(spec) -> Coating | None:
    """``None``/``"none"``: bare; ``"MgF2"``: MgF2 at 550 nm; ``{n, wavelength}``: custom.

    Raises :class:`~flaregen.errors.LensSpecError` naming the field and value otherwise.
    """
    if spec is None or (isinstance(spec, str) and spec.lower() in ("none", "uncoated")):
        return None
    if isinstance(spec, str) and spec.lower() == "mgf2":
        return Coating()
    if isinstance(spec, dict) and set(spec) <= {"n", "wavelength"}:
        return Coating(_coating_number(spec, "n", MGF2_INDEX),
                       _coating_number(spec, "wavelength", 550.0))
    raise LensSpecError(f"coating must be {_ACCEPTED}; got {show_value(spec)}")


def reflectance(n1, n2, coating: Coating | None, wavelength_nm):
    """Power reflectance at normal incidence between indices ``n1`` and ``n2``.

    A coating applies only between air (n = 1) and glass; cemented (glass-glass) interfaces are
    bare whatever the spec says.
    """
    n1 = np.asarray(n1, dtype=float)
    n2 = np.asarray(n2, dtype=float)
    bare = ((n1 - n2) / (n1 + n2)) ** 2
    if coating is None:
        return bare
    outer = np.minimum(n1, n2)
    glass = np.maximum(n1, n2)
    nc = coating.index
    r01 = (outer - nc) / (outer + nc)
    r12 = (nc - glass) / (nc + glass)
    delta = 2.0 * np.pi * nc * (coating.design_wavelength_nm / (4.0 * nc)) / np.asarray(
        wavelength_nm, dtype=float)
    phase = np.exp(-2j * delta)
    r = (r01 + r12 * phase) / (1.0 + r01 * r12 * phase)
    coated = np.abs(r) ** 2
    is_air_glass = np.isclose(outer, 1.0)
    return np.where(is_air_glass, coated, bare)


MIXED_DESIGN_NM = (460.0, 520.0, 580.0, 640.0)


def mixed_coatings(count: int) -> tuple[Coating, ...]:
    """Quarter-wave MgF2 layers whose design wavelengths cycle through
    :data:`MIXED_DESIGN_NM` surface by surface: a lens whose elements were coated apart, so
    that each ghost takes its own tint."""
    return tuple(Coating(MGF2_INDEX, MIXED_DESIGN_NM[i % len(MIXED_DESIGN_NM)])
                 for i in range(count))


def coating_from_text(text: str) -> Coating | None:
    """A coating from command-line text: ``none``, ``MgF2`` or ``INDEX:WAVELENGTH_NM``
    (a quarter-wave layer of that index tuned to that wavelength, e.g. ``1.38:550``)."""
    if isinstance(text, str) and ":" in text:
        index, _, wavelength = text.partition(":")
        try:
            spec = {"n": float(index), "wavelength": float(wavelength)}
        except ValueError:
            raise LensSpecError(f"coating {text!r}: expected INDEX:WAVELENGTH_NM, e.g. 1.38:550") \
                from None
        return parse_coating(spec)
    return parse_coating(text)
