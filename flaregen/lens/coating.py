"""The anti-reflection coatings a lens file can name, and how they are written.

A coating is a single quarter-wave film (:class:`Coating`, index and design wavelength) or a
:class:`FilmStack` of layers given by index and thickness (outer side first);
:func:`parse_coating` reads a lens file's coating field, :func:`coating_from_text` the
command line's, :func:`mixed_coatings` gives a lens coated element by element. Their optics
(reflectance at normal incidence and at any angle) is :mod:`flaregen.lens.thinfilm`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError, LensSpecError
from .glass import show_value

__all__ = ["MIXED_DESIGN_NM", "Coating", "FilmStack", "coating_from_text", "mixed_coatings",
           "parse_coating"]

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


@dataclass(frozen=True)
class FilmStack:
    """An immutable stack of lossless homogeneous films.

    ``layers`` holds ``(index, thickness_nm)`` pairs ordered from the outer medium towards the
    substrate. Indices must be finite and >= 1, thicknesses finite and >= 0 nm. An empty stack
    is a bare interface.
    """

    layers: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        try:
            pairs = tuple((float(n), float(d)) for n, d in self.layers)
        except (TypeError, ValueError):
            raise InputError(
                f"film layers must be (index, thickness_nm) pairs, got {self.layers!r}") from None
        for k, (n, d) in enumerate(pairs):
            if not (math.isfinite(n) and n >= 1.0):
                raise InputError(f"film layer {k}: index must be finite and >= 1, got {n!r}")
            if not (math.isfinite(d) and d >= 0.0):
                raise InputError(
                    f"film layer {k}: thickness must be finite and >= 0 nm, got {d!r}")
        object.__setattr__(self, "layers", pairs)

    @classmethod
    def quarter_wave(cls, index: float = 1.38, design_wavelength_nm: float = 550.0) -> FilmStack:
        """One film of optical thickness lambda0 / 4 at normal incidence: d = lambda0 / (4 n)."""
        lam = float(design_wavelength_nm)
        if not (math.isfinite(lam) and lam > 0.0):
            raise InputError(f"design wavelength must be finite and > 0 nm, got {lam!r}")
        n = float(index)
        if not (math.isfinite(n) and n >= 1.0):
            raise InputError(f"film index must be finite and >= 1, got {n!r}")
        return cls(((n, lam / (4.0 * n)),))

    @classmethod
    def from_layers(cls, layers) -> FilmStack:
        """A stack from an iterable of ``(index, thickness_nm)``, outer side first."""
        return cls(tuple(tuple(layer) for layer in layers))

    @staticmethod
    def from_coating(coating: Coating | FilmStack | None) -> FilmStack | None:
        """The stack of a lens-file coating: a quarter-wave
        :class:`~flaregen.lens.coating.Coating`, a stack as it is, None (bare).

        Like :func:`flaregen.lens.thinfilm.normal_reflectance`, a caller should apply it only
        between air and glass.
        """
        if coating is None or isinstance(coating, FilmStack):
            return coating
        return FilmStack.quarter_wave(coating.index, coating.design_wavelength_nm)

    def reversed(self) -> FilmStack:
        """The same films listed from the substrate side."""
        return FilmStack(self.layers[::-1])

    def __len__(self) -> int:
        return len(self.layers)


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
