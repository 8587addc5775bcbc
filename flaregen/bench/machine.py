"""What a measurement depends on, recorded beside it.

- :func:`stamp`: the machine (CPU model, cores, the vector-instruction flags that matter,
  OS), the date and the flaregen version; every JSON file a benchmark or report writes
  carries it (:func:`write_json`), and the documentation prints it under every table made
  from that file.
- :func:`machine_record`: the kernel benchmark's fuller record (the stamp's machine, the
  FMA peak measured in the run and its cross-check, the compiler and the flags it was given).

The peak is the core's own FMA loop (``cpp_runtime/fg_peak.hpp``: as many accumulator chains
as the target's vector registers hold); the cross-check is the core clock from a chain of
dependent integer additions, measured in the same run: the peak over the clock is the float32
FMA lanes per cycle, which two FMA pipes of the loop's vector width make ``2 * lanes``.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._version import __version__
from ..build.cache import Cache
from ..build.compiler import find_compiler, portable_flags, requested_flags

__all__ = ["cpu_flags", "cpu_model", "machine", "machine_record", "peak_check", "stamp",
           "write_json"]

# the instruction-set flags the kernels' speed depends on (g++ -march=native uses them)
VECTOR_FLAGS = ("sse4_2", "avx", "fma", "avx2", "avx512f", "avx512bw", "avx512vl")


def _cpuinfo_field(name: str) -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.split(":", 1)[0].strip() == name:
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_model() -> str:
    return (_cpuinfo_field("model name") or platform.processor() or platform.machine()
            or "unknown")


def cpu_flags() -> list[str]:
    """The flags of :data:`VECTOR_FLAGS` this CPU has (empty where /proc/cpuinfo is not)."""
    have = set((_cpuinfo_field("flags") or "").split())
    return [f for f in VECTOR_FLAGS if f in have]


def machine() -> dict:
    """CPU model, cores, vector flags and OS of this machine."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "flags": cpu_flags(),
            "os": f"{platform.system()} {platform.release()}",
            "python": platform.python_version()}


def stamp(command: Sequence[str] | None = None) -> dict:
    """``{"machine": ..., "date": ISO date, "flaregen": version, "command": argv,
    "load_average": 1-minute load when written}``: the stamp of every measurement file
    (``command`` defaults to this process's arguments)."""
    argv = list(sys.argv if command is None else command)
    if argv and argv[0].endswith(("flaregen", "cli.py", "__main__.py")):
        argv[0] = "flaregen"
    try:
        load = round(os.getloadavg()[0], 2)  # others' work on a shared machine shows here
    except OSError:
        load = None
    return {"machine": machine(), "date": datetime.date.today().isoformat(),
            "flaregen": __version__, "command": argv, "load_average": load}


def _plain(value):
    """JSON for numpy scalars, arrays and tuples-as-keys' values."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def write_json(path: str | Path, payload: dict, command: Sequence[str] | None = None) -> Path:
    """Write ``payload`` with its :func:`stamp` (key ``stamp``) as indented JSON."""
    path = Path(path)
    text = json.dumps({"stamp": stamp(command), **payload}, indent=1, default=_plain)
    path.write_text(text + "\n", "utf-8")
    return path


def _numba_version() -> str | None:
    try:
        import numba
    except ImportError:
        return None
    return numba.__version__


def peak_check(native, peaks: Sequence[float], clocks: Sequence[float]) -> dict:
    """The FMA peak (best run, G FMA/s) and its cross-check: the clock (best run, GHz), the
    lanes per cycle both give and what two FMA pipes of the peak loop's vectors would do."""
    peak, clock = max(peaks), max(clocks)
    expected = 2 * native.peak_lanes
    return {"fma_peak_gfma_per_s_per_core": peak,
            "fma_peak_median_run": float(statistics.median(peaks)),
            "fma_peak_runs": len(peaks), "fma_peak_chains": native.peak_chains,
            "fma_peak_lanes": native.peak_lanes, "core_clock_ghz": clock,
            "core_clock_median_run": float(statistics.median(clocks)),
            "fma_per_cycle": peak / clock, "fma_per_cycle_expected": expected,
            "fma_peak_agreement": peak / clock / expected}


def machine_record(module, peaks: Sequence[float], dtype: str,
                   clocks: Sequence[float]) -> dict:
    """What the kernel timings depend on: CPU, measured FMA peak (:func:`peak_check`),
    compiler and the flags it was given (from the module's build manifest; else as the
    build stage chooses them)."""
    compiler = find_compiler()
    requested = requested_flags(None).flags
    manifest = Cache().manifest(module.key) or {}
    flags = manifest.get("flags") or list(portable_flags(compiler, requested))
    check = peak_check(module.native, peaks, clocks)
    peak = check["fma_peak_gfma_per_s_per_core"]
    return {"cpu_model": cpu_model(), "cores": os.cpu_count(), "cpu_flags": cpu_flags(),
            **check, "fma_peak_dtype_gfma_per_s_per_core": peak * 4 / np.dtype(dtype).itemsize,
            "compiler_argv": list(compiler.argv), "compiler_version": compiler.version,
            "compiler_flags": list(flags), "compiler_flags_requested": list(requested),
            "compiler_flags_source": "build manifest" if manifest.get("flags")
            else "flaregen.build.compiler", "numpy": np.__version__,
            "numba": _numba_version()}
