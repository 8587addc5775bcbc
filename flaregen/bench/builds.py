"""Cold and warm renders, each a new ``flaregen render`` process (``flaregen bench --build``).

Takes render commands (label, arguments); :func:`render_runs` returns per command the wall
time of its cold runs (each in a fresh, empty ``FLAREGEN_CACHE``) and warm runs (the cache
the last cold run filled), and the CPU-seconds of every compiler run of the cold ones (the
compiler runs under GNU ``time``), split into kernel units, registry, ABI stamp (``stamp``;
the renderer core is built at install, not here) and link.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["RenderRun", "render_runs"]


@dataclass(frozen=True)
class RenderRun:
    """One render command: wall seconds of its cold and warm runs, and the compiler
    CPU-seconds of each cold run per kind (``units``, ``registry``, ``stamp``,
    ``link``, ``other``)."""

    label: str
    args: tuple[str, ...]
    cold_s: tuple[float, ...]
    warm_s: tuple[float, ...]
    compile_cpu: tuple[dict, ...] = field(default_factory=tuple)

    @staticmethod
    def median(values) -> float | None:
        return float(np.median(values)) if len(values) else None


def _compiler_kind(command: str) -> str:
    words = command.split()
    if " -shared" in command:
        return "link"
    if "fg_abi.cpp" in words:
        return "stamp"
    if "registry.cpp" in words:
        return "registry"
    if any(w.startswith("u_") and w.endswith(".cpp") for w in words):
        return "units"
    return "other"


def _compile_cpu(log: Path) -> dict:
    totals = dict.fromkeys(("units", "registry", "stamp", "link", "other"), 0.0)
    if not log.is_file():
        return totals
    for line in log.read_text(errors="replace").splitlines():
        parts = line.split(" ", 3)
        try:
            user, system = float(parts[1]), float(parts[2])
        except (IndexError, ValueError):
            continue
        totals[_compiler_kind(parts[3] if len(parts) > 3 else "")] += user + system
    return totals


def _run(args, env: dict, out_dir: Path) -> float:
    cmd = [sys.executable, "-m", "flaregen.cli", "render", "--quiet", *args,
           "--out", str(out_dir / "bench.exr")]
    start = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{shlex.join(cmd)} failed ({done.returncode}): "
                           f"{done.stderr.strip()[-500:]}")
    return elapsed


def render_runs(cases, cold: int = 3, warm: int = 3, say=None,
                extra_env: dict | None = None) -> list[RenderRun]:
    """Cold and warm wall times of ``cases`` ((label, args) pairs); see the module
    docstring. ``extra_env`` is added to every run's environment."""
    from ..build.compiler import find_compiler

    say = say or (lambda text: None)
    compiler = find_compiler()
    timer = shutil.which("time") or "/usr/bin/time"
    results = []
    with tempfile.TemporaryDirectory(prefix="flaregen-bench-") as scratch:
        root = Path(scratch)
        for label, args in cases:
            colds, warms, cpus = [], [], []
            cache = None
            for i in range(cold):
                cache = root / f"{label}-cache-{i}".replace(" ", "_").replace("/", "_")
                log = root / f"{label}-time-{i}.log".replace(" ", "_").replace("/", "_")
                env = {**os.environ, **(extra_env or {}), "FLAREGEN_CACHE": str(cache)}
                if os.access(timer, os.X_OK):
                    env["FLAREGEN_CXX"] = shlex.join([timer, "-a", "-o", str(log), "-f",
                                                      "%e %U %S %C", *compiler.argv])
                say(f"{label}: cold run {i + 1}/{cold}")
                colds.append(_run(args, env, root))
                cpus.append(_compile_cpu(log))
            env = {**os.environ, **(extra_env or {}), "FLAREGEN_CACHE": str(cache)}
            if cache is None:
                cache = root / "warm-cache"
                env["FLAREGEN_CACHE"] = str(cache)
                _run(args, env, root)
            for i in range(warm):
                say(f"{label}: warm run {i + 1}/{warm}")
                warms.append(_run(args, env, root))
            results.append(RenderRun(label, tuple(args), tuple(colds), tuple(warms),
                                     tuple(cpus)))
            for i in range(cold):
                shutil.rmtree(root / f"{label}-cache-{i}".replace(" ", "_").replace("/", "_"),
                              ignore_errors=True)
    return results
