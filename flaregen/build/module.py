"""The Python face of a built kernel library: kernel metadata and checked evaluation.

Takes the core's ``KernelLibrary`` over the library (its ``registry()``, ``evaluate`` and
``evaluate_scalar``; also ``render`` and the benchmark timers) and build facts; gives
:class:`Module`, whose ``kernels`` are frozen :class:`KernelInfo` records and whose
``evaluate*`` methods check shapes and dtypes before calling into C++:

- ``evaluate(name, X)``: rays as rows, ``X`` of shape (N, n_inputs), any real dtype; returns
  (N, n_outputs) in the kernel's dtype (converted and transposed around the batch kernel).
- ``evaluate_soa(name, inputs, out=None)``: zero-copy on C-contiguous (n_inputs, N) arrays of
  the kernel's dtype; returns ``out`` of shape (n_outputs, N).
- ``evaluate_scalar(name, X)``: like ``evaluate`` but one scalar kernel call per ray.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..codegen.sources import KernelSpec
from ..errors import InputError, OptionError

__all__ = ["KernelInfo", "Module"]

_SHOWN_NAMES = 20


@dataclass(frozen=True)
class KernelInfo(KernelSpec):
    """One kernel's registry entry (a :class:`KernelSpec` plus its index in the module);
    ``wavelength_nm`` is None when wavelength is an input."""

    index: int = -1

    @classmethod
    def from_registry(cls, index: int, entry: dict) -> KernelInfo:
        """Build from one dict of the native ``registry()`` list."""
        wavelength = float(entry["wavelength_nm"])
        return cls(index=index, name=str(entry["name"]), form=str(entry["form"]),
                   dtype=str(entry["dtype"]), inputs=tuple(entry["inputs"]),
                   outputs=tuple(entry["outputs"]),
                   terms_per_output=tuple(int(t) for t in entry["terms_per_output"]),
                   reflections=tuple(int(r) for r in entry["reflections"]),
                   wavelength_nm=None if wavelength < 0 else wavelength,
                   muls=int(entry["muls"]), adds=int(entry["adds"]), fmas=int(entry["fmas"]),
                   unit=str(entry["unit"]))

    @property
    def numpy_dtype(self) -> np.dtype:
        return np.dtype(self.dtype)


@dataclass(frozen=True, eq=False)
class Module:
    """A built, loaded module: ``native`` the core's ``KernelLibrary`` over it (it holds the
    library open), ``path`` the library's file (None without kernels), ``key`` the
    cache key, ``from_cache`` True when this build compiled nothing, ``build_seconds`` the
    time the build call took, ``kernels`` the registry (each names the compiled unit of its
    structure: kernels with equal structure share one)."""

    native: object
    path: Path | None
    key: str
    from_cache: bool
    build_seconds: float
    kernels: tuple[KernelInfo, ...]
    _by_name: dict[str, KernelInfo] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {k.name: k for k in self.kernels})

    @classmethod
    def wrap(cls, native, path: Path, key: str, from_cache: bool,
             build_seconds: float) -> Module:
        """A Module over ``native``, reading its registry."""
        kernels = tuple(KernelInfo.from_registry(i, entry)
                        for i, entry in enumerate(native.registry()))
        return cls(native, path, key, from_cache, build_seconds, kernels)

    @property
    def unit_count(self) -> int:
        """How many compiled units (distinct structures) the module holds."""
        return int(self.native.unit_count())

    def kernel(self, name: str) -> KernelInfo:
        """The kernel called ``name``; OptionError listing the known names otherwise."""
        try:
            return self._by_name[name]
        except (KeyError, TypeError):
            names = [k.name for k in self.kernels]
            shown = ", ".join(names[:_SHOWN_NAMES])
            if len(names) > _SHOWN_NAMES:
                shown += f", ... ({len(names) - _SHOWN_NAMES} more)"
            raise OptionError(f"no kernel {name!r} in module {self.key[:16]}; "
                              f"it has: {shown or 'no kernels'}") from None

    def evaluate(self, name: str, X, threads: int = 1) -> np.ndarray:
        """Batch-evaluate rays ``X`` (N, n_inputs); returns (N, n_outputs) in the kernel's
        dtype. ``threads`` splits the rays between that many threads."""
        info = self.kernel(name)
        X = _rows(info, X, "X")
        inputs = np.ascontiguousarray(X.T, dtype=info.numpy_dtype)
        outputs = np.empty((info.n_outputs, X.shape[0]), dtype=info.numpy_dtype)
        self.native.evaluate(info.index, inputs, outputs, _threads(threads))
        return np.ascontiguousarray(outputs.T)

    def evaluate_soa(self, name: str, inputs: np.ndarray, out: np.ndarray | None = None,
                     threads: int = 1) -> np.ndarray:
        """Batch-evaluate without copies: ``inputs`` a C-contiguous (n_inputs, N) array of
        the kernel's dtype; writes and returns ``out`` (n_outputs, N), allocated if None."""
        info = self.kernel(name)
        _check_soa(info, inputs, "inputs", info.n_inputs, None)
        n = inputs.shape[1]
        if out is None:
            out = np.empty((info.n_outputs, n), dtype=info.numpy_dtype)
        else:
            _check_soa(info, out, "out", info.n_outputs, n)
        self.native.evaluate(info.index, inputs, out, _threads(threads))
        return out

    def evaluate_scalar(self, name: str, X) -> np.ndarray:
        """Evaluate rays ``X`` (N, n_inputs) with one scalar kernel call per ray; returns
        (N, n_outputs) in the kernel's dtype."""
        info = self.kernel(name)
        X = np.ascontiguousarray(_rows(info, X, "X"), dtype=info.numpy_dtype)
        outputs = np.empty((X.shape[0], info.n_outputs), dtype=info.numpy_dtype)
        self.native.evaluate_scalar(info.index, X, outputs)
        return outputs


def _rows(info: KernelInfo, X, what: str) -> np.ndarray:
    X = np.asarray(X)
    if X.ndim != 2 or X.shape[1] != info.n_inputs:
        raise InputError(f"kernel {info.name!r}: {what} must have shape (N, {info.n_inputs}) "
                         f"(columns {', '.join(info.inputs)}); got shape {X.shape}")
    if not (np.issubdtype(X.dtype, np.floating) or np.issubdtype(X.dtype, np.integer)):
        raise InputError(f"kernel {info.name!r}: {what} must be real numbers; "
                         f"got dtype {X.dtype}")
    return X


def _check_soa(info: KernelInfo, a, what: str, rows: int, n: int | None) -> None:
    writeable = what == "out"
    expected = (f"a C-contiguous{' writeable' if writeable else ''} {info.dtype} array of "
                f"shape ({rows}, {'N' if n is None else n})")
    if not isinstance(a, np.ndarray):
        raise InputError(f"kernel {info.name!r}: {what} must be {expected}; "
                         f"got {type(a).__name__}")
    ok = (a.ndim == 2 and a.shape[0] == rows and (n is None or a.shape[1] == n)
          and a.dtype == info.numpy_dtype and a.flags.c_contiguous
          and (a.flags.writeable or not writeable))
    if not ok:
        layout = "C-contiguous" if a.flags.c_contiguous else "not C-contiguous"
        raise InputError(f"kernel {info.name!r}: {what} must be {expected}; "
                         f"got a {layout} {a.dtype} array of shape {a.shape}")


def _threads(threads: int) -> int:
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
        raise OptionError(f"threads must be a positive integer; got {threads!r}")
    return int(threads)
