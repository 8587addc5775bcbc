"""Benchmark: the generated variants' speed and fidelity, measured side by side in one run.

Takes systems to time (by default a lens's brightest 2-bounce ghost at each degree, and a
dense degree-5, 5-input, 4-output system like the architecture's independent experiment),
forms, a dtype and thread counts; returns a :class:`BenchReport`:

- per (system, form, threads): ns per ray and rays per second of batch evaluation (median of
  repeated runs after a warm-up, timed in C++), ns per ray of per-ray (scalar) calls on the
  same inputs, the cost model (multiplies, additions, FMAs per ray), the fraction of this
  machine's FMA peak it reaches (the peak is measured in the same run by a 16-chain FMA loop),
  the speed-up over the seed's ``table`` form and over NumPy (``PolySystem.evaluate``, what a
  Python user would write), the kernel's max and RMS sensor error against the exact tracer in
  pixels, its terms, and the compile time of its translation unit;
- a pruning sweep (the seed's figure 14): for ``bound`` and ``budget`` levels, the Horner
  kernel's time against the L-infinity difference of a small ghost render to the all-terms
  render (same seed and samples), with the measured max error.

Every ratio compares numbers taken in this run, so they hold on a noisy machine.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from .accuracy import ACCURACY_SEED, sensor_error
from .build import build, compile_seconds
from .codegen import FORMS as FORM_TABLE
from .codegen import generate, lower
from .domain import landing_samples, sample_domain
from .errors import OptionError
from .ghosts import enumerate_ghosts, path_transmission
from .jit import compile_systems
from .lens.model import Lens
from .passes import apply_passes
from .poly.basis import monomial_exponents
from .poly.system import PolySystem
from .poly.transfer import ghost_system

__all__ = ["BenchReport", "BenchRow", "SweepRow", "brightest_ghost", "dense_system",
           "run_bench", "run_sweep"]

FORMS = tuple(FORM_TABLE)
PEAK_REPEATS, PEAK_ITERATIONS = 41, 100_000
NUMPY_RAYS = 8192
SWEEP_LEVELS = (("bound", "1e-4"), ("bound", "1e-3"), ("bound", "1e-2"), ("bound", "1e-1"),
                ("bound", "1"), ("budget", "0.25px"), ("budget", "1px"), ("budget", "4px"),
                ("budget", "16px"), ("budget", "64px"), ("budget", "256px"))


@dataclass(frozen=True)
class BenchRow:
    system: str
    degree: int
    form: str
    dtype: str
    threads: int
    terms: int
    ns_per_ray: float
    rays_per_s: float
    scalar_ns_per_ray: float
    numpy_ns_per_ray: float
    muls: int
    adds: int
    fmas: int
    fma_peak_fraction: float
    speedup_vs_table: float | None
    speedup_vs_numpy: float
    max_error_px: float | None
    rms_error_px: float | None
    compile_s: float | None


@dataclass(frozen=True)
class SweepRow:
    method: str
    level: str
    terms: int
    ns_per_ray: float
    speedup: float
    max_error_px: float
    image_linf: float
    image_linf_relative: float


@dataclass(frozen=True)
class BenchReport:
    lens: str | None
    machine: dict
    rows: tuple[BenchRow, ...]
    sweep: tuple[SweepRow, ...] = ()
    settings: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"lens": self.lens, "machine": self.machine, "settings": self.settings,
                "rows": [asdict(r) for r in self.rows], "sweep": [asdict(s) for s in self.sweep]}


def brightest_ghost(lens: Lens) -> tuple[int, ...]:
    """The 2-bounce ghost with the largest Fresnel intensity estimate at 550 nm."""
    ghosts = enumerate_ghosts(lens, 2)
    return max(ghosts, key=lambda g: path_transmission(lens, g, 550.0)).reflections


def dense_system(degree: int = 5, inputs: int = 5, outputs: int = 4, seed: int = 0) -> PolySystem:
    """A dense random polynomial system (every monomial up to ``degree``)."""
    rng = np.random.default_rng(seed)
    exps = monomial_exponents(inputs, degree)
    terms = {f"o{k}": [(float(rng.normal()), tuple(int(v) for v in e)) for e in exps]
             for k in range(outputs)}
    return PolySystem.from_terms([f"u{i}" for i in range(inputs)], terms)


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def _batch_size(module, index: int, soa: np.ndarray, out: np.ndarray, rays: int) -> int:
    """Rays per timed batch: ``rays``, fewer for slow kernels (about 20 ms a run at most)."""
    probe = min(rays, 1024)
    ns = _median(module.native.time_batch(index, np.ascontiguousarray(soa[:, :probe]),
                                          np.ascontiguousarray(out[:, :probe]), 3, 1))
    return int(min(rays, max(probe, 2e7 / max(ns, 1e-3))) // 64 * 64)


def _numpy_ns(system: PolySystem, x: np.ndarray, repeats: int) -> float:
    system.evaluate(x[:64])
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        system.evaluate(x)
        times.append((time.perf_counter() - start) * 1e9 / len(x))
    return _median(times)


def _fidelity(module, name: str, system: PolySystem, lens, samples: int):
    if lens is None or system.info.lens is None:
        return None, None
    data = landing_samples(lens, system.info.ghost, system.info.wavelength_nm, samples,
                           ACCURACY_SEED)
    inputs = data.inputs[:, :system.n_inputs]
    err = sensor_error(system, inputs, data.exact, outputs=module.evaluate(name, inputs))
    pixel = lens.sensor.pixel_mm
    return float(err.max() / pixel), float(np.sqrt(np.mean(err**2)) / pixel)


def _inputs(system: PolySystem, lens, n: int) -> np.ndarray:
    rng = np.random.default_rng(11)
    if lens is not None and system.inputs[:4] == ("x", "y", "dx", "dy"):
        x = sample_domain(lens, n, rng, spectral="lambda" in system.inputs)
        return x[:, :system.n_inputs]
    return rng.uniform(-1.0, 1.0, (n, system.n_inputs))


def run_bench(systems: Sequence[tuple[str, PolySystem, Lens | None]],
              forms: Sequence[str] = FORMS, dtype: str = "float32",
              threads: Sequence[int] = (1,), rays: int = 1 << 16, repeats: int = 7,
              accuracy_samples: int = 5000,
              progress: Callable[[str], None] | None = None) -> BenchReport:
    """Time and check ``systems`` (label, system, lens or None) in every form.

    The FMA peak is measured in short runs (about a millisecond each, like one timed batch)
    before and after each system's timings, and the best run is the peak: a shared machine
    only ever slows a measurement down, and long runs are the likeliest to be preempted.
    """
    for form in forms:
        if form not in FORMS:
            raise OptionError(f"unknown form {form!r}; accepted: {', '.join(FORMS)}")
    if rays < 256 or repeats < 1:
        raise OptionError("bench needs rays >= 256 and repeats >= 1")
    say = progress or (lambda text: None)
    named = {f"{label}_{form}": system for label, system, _ in systems for form in forms}
    form_of = {f"{label}_{form}": form for label, _, _ in systems for form in forms}
    say(f"building {len(named)} kernels")
    sources = generate(named, form=form_of, dtype=dtype)
    module = build(sources)
    compile_s = compile_seconds(sources)
    np_dtype = np.float32 if dtype == "float32" else np.float64
    peaks = list(module.native.fma_peak(PEAK_REPEATS, PEAK_ITERATIONS))
    measured = []
    for label, system, lens in systems:
        say(f"timing {label}")
        x = _inputs(system, lens, rays)
        soa = np.ascontiguousarray(x.T, dtype=np_dtype)
        out = np.empty((system.n_outputs, rays), dtype=np_dtype)
        n_scalar = min(rays, 4096)
        aos = np.ascontiguousarray(x[:n_scalar], dtype=np_dtype)
        aos_out = np.empty((n_scalar, system.n_outputs), np_dtype)
        numpy_ns = _numpy_ns(system, x[:NUMPY_RAYS], max(3, repeats // 2))
        for form in forms:
            name = f"{label}_{form}"
            index = module.kernel(name).index
            n = _batch_size(module, index, soa, out, rays)
            soa_n = np.ascontiguousarray(soa[:, :n])
            out_n = np.empty((system.n_outputs, n), dtype=np_dtype)
            batch = {t: _median(module.native.time_batch(index, soa_n, out_n, repeats, t))
                     for t in threads}
            scalar = _median(module.native.time_scalar(index, aos, aos_out, repeats))
            fidelity = _fidelity(module, name, system, lens, accuracy_samples)
            measured.append((label, system, form, batch, scalar, numpy_ns, fidelity))
        peaks.extend(module.native.fma_peak(PEAK_REPEATS, PEAK_ITERATIONS))
    peak = max(peaks)
    table = {(label, t): batch[t] for label, _, form, batch, *_ in measured if form == "table"
             for t in batch}
    rows = []
    for label, system, form, batch, scalar, numpy_ns, (max_px, rms_px) in measured:
        cost = lower(system, form).cost
        ops = cost.muls + cost.adds + cost.fmas
        for t, ns in batch.items():
            reference = table.get((label, t))
            rows.append(BenchRow(
                system=label, degree=system.degree, form=form, dtype=dtype, threads=t,
                terms=system.terms, ns_per_ray=ns, rays_per_s=1e9 / ns, scalar_ns_per_ray=scalar,
                numpy_ns_per_ray=numpy_ns, muls=cost.muls, adds=cost.adds, fmas=cost.fmas,
                fma_peak_fraction=ops / ns / (peak * t),
                speedup_vs_table=None if reference is None else reference / ns,
                speedup_vs_numpy=numpy_ns / ns, max_error_px=max_px, rms_error_px=rms_px,
                compile_s=compile_s.get(f"k_{label}_{form}.cpp")))
    machine = {"cores": os.cpu_count(), "fma_peak_gfma_per_s_per_core": peak,
               "fma_peak_median_run": _median(peaks), "fma_peak_runs": len(peaks),
               "compiler_flags": "default (see flaregen.build.compiler.DEFAULT_FLAGS)"}
    return BenchReport(lens=None, machine=machine, rows=tuple(rows))


def _max_error_px(system: PolySystem, lens: Lens, ghost) -> float:
    data = landing_samples(lens, ghost, 550.0, 5000, ACCURACY_SEED)
    return float(sensor_error(system, data.inputs, data.exact).max() / lens.sensor.pixel_mm)


def run_sweep(lens: Lens, ghost, degree: int, dtype: str = "float32", rays: int = 1 << 16,
              repeats: int = 7, levels=SWEEP_LEVELS, samples: int = 400_000,
              progress: Callable[[str], None] | None = None) -> tuple[SweepRow, ...]:
    """The seed's figure 14: Horner kernel time against the image L-infinity difference to
    the all-terms render, for pruning levels of ``bound`` and ``budget``."""
    from .render import PointLight, compare_images, render_scene

    say = progress or (lambda text: None)
    base = ghost_system(lens, ghost, degree)
    systems = {"all": base}
    for method, level in levels:
        systems[f"{method}_{level.replace('.', 'p').replace('-', 'm')}"] = apply_passes(
            base, [f"{method}:{level}"], lens=lens)
    say(f"sweep: building {len(systems)} kernels")
    module = compile_systems(systems, form="horner", dtype=dtype)
    np_dtype = np.float32 if dtype == "float32" else np.float64
    x = _inputs(base, lens, rays)
    soa = np.ascontiguousarray(x.T, dtype=np_dtype)
    out = np.empty((base.n_outputs, rays), dtype=np_dtype)
    times = {n: _median(module.native.time_batch(module.kernel(n).index, soa, out, repeats, 1))
             for n in systems}
    theta = 0.4 * lens.field_angle_deg / math.sqrt(2.0)
    light = PointLight(theta, theta)
    # the whole pupil is sampled so that every level draws the same rays (the pre-pass would
    # keep slightly different cells for each kernel): the difference is the polynomials' alone
    options = {"width": 192, "height": 108, "wavelengths": 1, "samples": samples,
               "ghosts_only": True, "ghosts": (tuple(ghost),), "degree": degree,
               "dtype": dtype, "restrict_pupil": False}
    say("sweep: rendering the all-terms image")
    reference = render_scene(lens, light, **options).image
    rows = [SweepRow(method="none", level="-", terms=base.terms, ns_per_ray=times["all"],
                     speedup=1.0, max_error_px=_max_error_px(base, lens, ghost),
                     image_linf=0.0, image_linf_relative=0.0)]
    for (method, level), name in zip(levels, list(systems)[1:], strict=True):
        say(f"sweep: {method}:{level}")
        image = render_scene(lens, light, prune=(f"{method}:{level}",), **options).image
        metrics = compare_images(image, reference)
        rows.append(SweepRow(method=method, level=level, terms=systems[name].terms,
                             ns_per_ray=times[name], speedup=times["all"] / times[name],
                             max_error_px=_max_error_px(systems[name], lens, ghost),
                             image_linf=metrics.linf,
                             image_linf_relative=metrics.linf / max(metrics.reference_max,
                                                                    1e-300)))
    return tuple(rows)
