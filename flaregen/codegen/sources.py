"""GeneratedSources: the C++ files the code generator emits for one module.

The build stage needs only ``files``; ``units`` and ``kernels`` say what each unit and kernel
is, for reports and tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["GeneratedSources", "KernelSpec", "UnitSpec"]


@dataclass(frozen=True)
class UnitSpec:
    """One compiled unit: the code of an exponent structure in a form and dtype.

    ``name`` is ``u_`` and a digest of (form, dtype, inputs normalised or not, the exponents
    of every output), so kernels with equal structure share it whatever their coefficients.
    """

    name: str
    form: str
    dtype: str
    n_inputs: int
    n_outputs: int
    normalised: bool
    n_coefficients: int
    terms_per_output: tuple[int, ...]
    muls: int = 0
    adds: int = 0
    fmas: int = 0


@dataclass(frozen=True)
class KernelSpec:
    """What one generated kernel evaluates (mirrors its registry entry): a unit and the
    packed coefficient block it runs on."""

    name: str
    form: str
    dtype: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    terms_per_output: tuple[int, ...]
    reflections: tuple[int, ...] = ()
    wavelength_nm: float | None = None
    muls: int = 0
    adds: int = 0
    fmas: int = 0
    unit: str = ""

    @property
    def terms(self) -> int:
        """Terms over all outputs."""
        return sum(self.terms_per_output)

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)


@dataclass(frozen=True)
class GeneratedSources:
    """Emitted translation units: ``files`` is a tuple of (file name, text); every ``.cpp``
    is compiled on its own (one per unit, plus ``registry.cpp`` with the kernels'
    coefficients) against the kernel ABI headers and linked, with an ABI stamp, into a kernel
    library that the prebuilt core loads."""

    files: tuple[tuple[str, str], ...]
    kernels: tuple[KernelSpec, ...] = ()
    units: tuple[UnitSpec, ...] = ()
    out_dir: Path | None = field(default=None, compare=False)

    def text(self, name: str) -> str:
        for file_name, text in self.files:
            if file_name == name:
                return text
        raise KeyError(name)
