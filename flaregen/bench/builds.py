"""Build-side benchmarks, measured side by side in one run (a command, not a timed test).

- :func:`render_runs`: wall time of cold (a fresh ``FLAREGEN_CACHE`` per run) and warm
  ``flaregen render`` commands, and the CPU-seconds of every compiler run of the cold ones
  (the compiler is run under GNU ``time``), split into kernel units, registry, ABI stamp
  (``stamp``; the pybind11 core is built at install, not here) and link.
- :func:`refit_table`: per path, the max sensor error on held-out rays and the rays traced
  of one refit per wavelength (before) and of the joint refit per path (now).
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

__all__ = ["RefitRow", "RenderRun", "refit_table", "render_runs"]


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


@dataclass(frozen=True)
class RefitRow:
    """One path: max sensor px error (held-out rays, worst wavelength), rays traced and
    seconds of the per-wavelength refits (``old``) and of the joint refit (``new``)."""

    path: str
    terms: int
    old_px: float
    new_px: float
    old_rays: int
    new_rays: int
    old_s: float
    new_s: float


def refit_table(lens, degree: int = 3, wavelengths: int = 12, paths: int = 4,
                samples: int = 20000, say=None, isolated: bool = False) -> list[RefitRow]:
    """Refit the first ``paths`` paths both ways (uncached) and measure both against the
    exact tracer on held-out rays (:func:`flaregen.measure_accuracy`). ``isolated`` runs it
    all in one worker process with one BLAS thread (as the renderer's refits run), so that
    a busy machine's BLAS threads do not distort the times."""
    if isolated:
        import concurrent.futures as cf
        import multiprocessing

        from ..workers import main_hidden

        if say is not None:
            say(f"refitting {paths} paths of {lens.name} at degree {degree} in a worker")
        context = multiprocessing.get_context("spawn")
        with main_hidden(), cf.ProcessPoolExecutor(1, mp_context=context) as pool:
            return pool.submit(refit_table, lens, degree, wavelengths, paths,
                               samples).result()
    from ..accuracy import measure_accuracy
    from ..domain import _landing_samples
    from ..kernels import _shared_structure, kernel_name, lens_paths, render_wavelengths
    from ..passes.refit import refit, refit_wavelengths
    from ..passes.refit_jobs import JOINT_SAMPLES_FACTOR
    from ..path import path_label
    from ..poly.transfer import ghost_systems
    from ..trace import TRACE_COUNTS as counts
    from ..vignetting import clipping_events

    say = say or (lambda text: None)
    wls = render_wavelengths(wavelengths)
    rows = []
    for path in lens_paths(lens, True, (2,))[:paths]:
        say(f"refitting {path_label(path)}")
        per = {kernel_name(path, k): s for k, s in enumerate(
            ghost_systems(lens, path, degree, wls, rims=clipping_events(lens, path)))}
        base = list(_shared_structure(per, [], lens, unite=True).values())
        _landing_samples.cache_clear()
        rays0, t0 = counts["rays"], time.perf_counter()
        old = [refit(s, lens, samples=samples) for s in base]
        old_rays, old_s = counts["rays"] - rays0, time.perf_counter() - t0
        _landing_samples.cache_clear()
        rays0, t0 = counts["rays"], time.perf_counter()
        new = refit_wavelengths(base, lens, samples=round(JOINT_SAMPLES_FACTOR * samples))
        new_rays, new_s = counts["rays"] - rays0, time.perf_counter() - t0

        def worst(systems):
            return max(measure_accuracy(s, lens, samples=5000).max_px for s in systems)

        rows.append(RefitRow(path_label(path), max(base[0].terms_per_output), worst(old),
                             worst(new), old_rays, new_rays, old_s, new_s))
    return rows
