"""GeneratedSources: the C++ files the code generator emits for one module.

The build stage needs only ``files``; ``kernels`` carries what each kernel is, for reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["GeneratedSources", "KernelSpec"]


@dataclass(frozen=True)
class KernelSpec:
    """What one generated kernel evaluates (mirrors its registry entry)."""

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
    is compiled on its own (one per kernel, plus ``registry.cpp``) against the runtime
    headers and linked with the cached bindings object."""

    files: tuple[tuple[str, str], ...]
    kernels: tuple[KernelSpec, ...] = ()
    out_dir: Path | None = field(default=None, compare=False)

    def text(self, name: str) -> str:
        for file_name, text in self.files:
            if file_name == name:
                return text
        raise KeyError(name)
