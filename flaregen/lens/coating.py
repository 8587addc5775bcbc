"""Reflectance of an interface at normal incidence, bare or with a single-layer AR coating.

Takes the indices on both sides, an optional :class:`Coating` and a wavelength; returns the
power reflectance R (the transmittance is 1 - R; the film is lossless so R is the same from
either side). Bare interface: R = ((n1 - n2) / (n1 + n2))^2. Coated: a quarter-wave film of
index n_c and thickness lambda0 / (4 n_c) between the outer medium (air) and the glass, by the
thin-film (Airy) formula r = (r01 + r12 e^{-2 i delta}) / (1 + r01 r12 e^{-2 i delta}) with
delta = 2 pi n_c d / lambda.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LensSpecError

__all__ = ["Coating", "parse_coating", "reflectance"]

MGF2_INDEX = 1.38


@dataclass(frozen=True)
class Coating:
    """Single-layer quarter-wave anti-reflection film."""

    index: float = MGF2_INDEX
    design_wavelength_nm: float = 550.0

    def __post_init__(self):
        if not 1.0 < self.index < 3.0:
            raise LensSpecError(f"coating index {self.index} outside 1 < n < 3")
        if not 200.0 <= self.design_wavelength_nm <= 2500.0:
            raise LensSpecError(
                f"coating wavelength {self.design_wavelength_nm} nm outside 200-2500 nm")


def parse_coating(spec) -> Coating | None:
    """``None``/``"none"``: bare; ``"MgF2"``: MgF2 at 550 nm; ``{n, wavelength}``: custom."""
    if spec is None or (isinstance(spec, str) and spec.lower() in ("none", "uncoated")):
        return None
    if isinstance(spec, str) and spec.lower() == "mgf2":
        return Coating()
    if isinstance(spec, dict) and set(spec) <= {"n", "wavelength"}:
        return Coating(float(spec.get("n", MGF2_INDEX)), float(spec.get("wavelength", 550.0)))
    raise LensSpecError(
        f"coating must be 'none', 'MgF2' or {{n = 1.38, wavelength = 550}}; got {spec!r}")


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
