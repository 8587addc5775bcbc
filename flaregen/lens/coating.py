"""Reflectance of an interface at normal incidence, bare or with an anti-reflection coating.

Takes the indices on both sides, an optional coating (a quarter-wave :class:`Coating`, or a
:class:`~flaregen.lens.thinfilm.FilmStack` of layers given by index and thickness) and a
wavelength; returns the power reflectance R (the transmittance is 1 - R; the films are
lossless so R is the same from either side). Bare interface: R = ((n1 - n2) / (n1 + n2))^2.
Quarter-wave coating: a film of index n_c and thickness lambda0 / (4 n_c) between the outer
medium (air) and the glass, by the thin-film (Airy) formula
r = (r01 + r12 e^{-2 i delta}) / (1 + r01 r12 e^{-2 i delta}) with delta = 2 pi n_c d / lambda.
A film stack: :func:`flaregen.lens.thinfilm.reflectance` at normal incidence.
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


_ACCEPTED = ("'none', 'MgF2', {n = 1.38, wavelength = 550} (quarter-wave), {n = 1.38, "
             "thickness = 99.6} (nm) or {layers = [[1.38, 99.6], [2.05, 134.1]]} (outer side "
             "first)")
MAX_LAYERS = 64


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


def _layer(entry, k: int) -> tuple[float, float]:
    if not isinstance(entry, list | tuple) or len(entry) != 2:
        raise LensSpecError(f"coating layer {k}: expected [index, thickness_nm], got "
                            f"{show_value(entry)}")
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in entry):
        raise LensSpecError(f"coating layer {k}: {show_value(entry)} is not two numbers "
                            "[index, thickness_nm]")
    n, d = float(entry[0]), float(entry[1])
    if not (1.0 <= n < 5.0 and 0.0 <= d <= 100_000.0):  # (NaN fails)
        raise LensSpecError(f"coating layer {k}: index {n} must lie in 1..5 and thickness "
                            f"{d} nm in 0..100000")
    return n, d


def _stack(layers):
    from .thinfilm import FilmStack

    if not isinstance(layers, list | tuple) or not 1 <= len(layers) <= MAX_LAYERS:
        raise LensSpecError(f"coating layers must be a list of 1..{MAX_LAYERS} [index, "
                            f"thickness_nm] pairs, got {show_value(layers)}")
    return FilmStack(tuple(_layer(entry, k) for k, entry in enumerate(layers)))


def parse_coating(spec):
    """``None``/``"none"``: bare; ``"MgF2"``: MgF2 at 550 nm; ``{n, wavelength}``: a
    quarter-wave layer; ``{n, thickness}`` or ``{layers}``: a film stack
    (:class:`~flaregen.lens.thinfilm.FilmStack`, thicknesses in nm, outer side first).

    Raises :class:`~flaregen.errors.LensSpecError` naming the field and value otherwise.
    """
    if spec is None or (isinstance(spec, str) and spec.lower() in ("none", "uncoated")):
        return None
    if isinstance(spec, str) and spec.lower() == "mgf2":
        return Coating()
    if isinstance(spec, dict) and set(spec) <= {"n", "wavelength"}:
        return Coating(_coating_number(spec, "n", MGF2_INDEX),
                       _coating_number(spec, "wavelength", 550.0))
    if isinstance(spec, dict) and set(spec) == {"n", "thickness"}:
        return _stack([[spec["n"], spec["thickness"]]])
    if isinstance(spec, dict) and set(spec) == {"layers"}:
        return _stack(spec["layers"])
    raise LensSpecError(f"coating must be {_ACCEPTED}; got {show_value(spec)}")


def reflectance(n1, n2, coating, wavelength_nm):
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
    if not isinstance(coating, Coating):  # a film stack: thin-film optics at cos = 1
        from .thinfilm import reflectance as stack_reflectance

        rs, _ = stack_reflectance(outer, glass, coating, wavelength_nm, 1.0)
        return np.where(np.isclose(outer, 1.0), rs, bare)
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
