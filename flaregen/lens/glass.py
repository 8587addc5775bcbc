"""Optical media and their dispersion n(lambda).

Takes a glass name (looked up in the bundled catalogue ``data/glasses.toml``), ``"air"``, or a
``{nd, vd}`` mapping; returns a :class:`Medium` whose :meth:`Medium.index` gives the refractive
index at wavelengths in nanometres. Formulas (lambda in micrometres inside):

- Sellmeier (Schott form): n^2 = 1 + sum_i B_i l^2 / (l^2 - C_i).
- Cauchy from (nd, Vd): n = A + B / l^2 with B = (nd - 1) / Vd * lC^2 lF^2 / (lC^2 - lF^2) and
  A = nd - B / ld^2 (lC = 0.6563, lF = 0.4861, ld = 0.587561 um); about 1e-3 accurate over
  450-650 nm for a dense flint.

The index methods use only arithmetic and a duck-typed square root, so the same formula runs
on floats, numpy arrays and truncated power series (used for the wavelength input of the
polynomial systems).
"""

from __future__ import annotations

import functools
import math
import reprlib
import tomllib
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from ..errors import GlassError, OptionError
from ..numeric import sqrt

__all__ = ["AIR", "ND_RANGE", "VD_RANGE", "WAVELENGTH_RANGE_NM", "CauchyGlass",
           "ConstantMedium", "Medium", "SellmeierGlass", "catalogue", "checked_wavelengths",
           "numeric_glass", "show_value"]

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlevel = 3


def show_value(value: Any) -> str:
    """A short repr for error messages: truncated, safe for deep nesting and huge ints."""
    try:
        return _REPR.repr(value)
    except (ValueError, RecursionError):
        if isinstance(value, int):
            return f"an integer of {value.bit_length()} bits"
        return f"a {type(value).__name__}"


LAMBDA_C_UM = 0.6563
LAMBDA_F_UM = 0.4861
LAMBDA_D_UM = 0.587561


@dataclass(frozen=True)
class Medium:
    """An isotropic optical medium; subclasses define :meth:`index_um`."""

    name: str

    def index_um(self, lam_um):
        """Refractive index at wavelength ``lam_um`` (micrometres, any arithmetic type)."""
        raise NotImplementedError

    def index(self, wavelength_nm):
        """Refractive index at ``wavelength_nm`` (float or array, nanometres)."""
        return self.index_um(np.asarray(wavelength_nm, dtype=float) * 1e-3)

    @property
    def is_air(self) -> bool:
        return False


@dataclass(frozen=True)
class ConstantMedium(Medium):
    """A medium with one index at every wavelength (air is n = 1 relative to itself)."""

    n: float = 1.0

    def index_um(self, lam_um):
        return lam_um * 0.0 + self.n

    @property
    def is_air(self) -> bool:
        return self.name == "air"


@dataclass(frozen=True)
class SellmeierGlass(Medium):
    """A catalogue glass with three-term Schott Sellmeier coefficients."""

    B: tuple[float, float, float] = (0.0, 0.0, 0.0)
    C: tuple[float, float, float] = (0.0, 0.0, 0.0)
    nd: float | None = None
    vd: float | None = None
    source: str = ""

    def index_um(self, lam_um):
        l2 = lam_um * lam_um
        n2 = 1.0
        for b, c in zip(self.B, self.C, strict=True):
            n2 = n2 + b * l2 / (l2 - c)
        return sqrt(n2)


@dataclass(frozen=True)
class CauchyGlass(Medium):
    """A glass known only by its (nd, Vd): two-term Cauchy model."""

    nd: float = 1.5
    vd: float = 60.0

    @property
    def coefficients(self) -> tuple[float, float]:
        """(A, B) of n = A + B / lambda_um^2."""
        lc2, lf2 = LAMBDA_C_UM**2, LAMBDA_F_UM**2
        b = (self.nd - 1.0) / self.vd * lc2 * lf2 / (lc2 - lf2)
        return self.nd - b / LAMBDA_D_UM**2, b

    def index_um(self, lam_um):
        a, b = self.coefficients
        return a + b / (lam_um * lam_um)


AIR = ConstantMedium("air", 1.0)


@functools.cache
def catalogue() -> dict[str, SellmeierGlass]:
    """The bundled glass catalogue, keyed by upper-case name."""
    text = resources.files("flaregen.lens").joinpath("data/glasses.toml").read_text("utf-8")
    table = tomllib.loads(text)
    out = {}
    for name, entry in table.items():
        out[name.upper()] = SellmeierGlass(
            name=name, B=tuple(entry["B"]), C=tuple(entry["C"]),
            nd=entry.get("nd"), vd=entry.get("vd"), source=entry.get("source", ""))
    return out


ND_RANGE = (1.0, 3.0)
VD_RANGE = (5.0, 120.0)


def _finite(value: Any) -> float | None:
    """``value`` as a finite float, or None for bools, non-numbers, overflow and nan/inf."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def numeric_glass(spec: dict) -> CauchyGlass:
    """A Cauchy glass from ``{nd, vd[, name]}`` within :data:`ND_RANGE` and :data:`VD_RANGE`."""
    keys = sorted(show_value(k) if not isinstance(k, str) else k for k in spec)
    unknown = set(spec) - {"nd", "vd", "name"}
    if unknown or not {"nd", "vd"} <= set(spec):
        raise GlassError(
            f"a glass given by numbers needs exactly the keys nd and vd (optional name); "
            f"got {show_value(keys)}")
    nd, vd = _finite(spec["nd"]), _finite(spec["vd"])
    if nd is None or vd is None:
        raise GlassError(f"nd and vd must be finite numbers, got nd={show_value(spec['nd'])}, "
                         f"vd={show_value(spec['vd'])}")
    if not ND_RANGE[0] <= nd <= ND_RANGE[1] or not VD_RANGE[0] <= vd <= VD_RANGE[1]:
        raise GlassError(f"glass nd={nd:g} vd={vd:g} is outside the accepted range "
                         "1 <= nd <= 3, 5 <= vd <= 120")
    name = spec.get("name")
    if name is not None and not isinstance(name, str):
        raise GlassError(f"a glass name must be a string, got {show_value(name)}")
    return CauchyGlass(name=name or f"nd{nd:g}/vd{vd:g}", nd=nd, vd=vd)


WAVELENGTH_RANGE_NM = (200.0, 2500.0)


def checked_wavelengths(wavelength_nm) -> np.ndarray:
    """The wavelengths as an array; raises OptionError outside 200-2500 nm (where the
    dispersion formulas hold)."""
    try:
        wl = np.asarray(wavelength_nm, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"wavelengths must be numbers in nm, got {wavelength_nm!r}") from None
    lo, hi = WAVELENGTH_RANGE_NM
    if wl.size == 0 or not np.all((wl >= lo) & (wl <= hi)):
        raise OptionError(f"wavelengths must lie in {lo:g}-{hi:g} nm, got {wavelength_nm!r}")
    return wl
