"""The kernel benchmark: the generated forms' speed and fidelity against the baselines.

Takes systems to time (by default a lens's brightest 2-bounce ghost at each degree, and a
dense degree-5, 5-input, 4-output system like the architecture's independent experiment),
forms, a dtype and thread counts; returns a :class:`BenchReport`: per (system, form,
threads) ns per ray and rays per second of batch evaluation (median of repeated runs after a
warm-up, timed in C++), ns per ray of per-ray (scalar) calls on the same inputs, the cost
model (multiplies, additions, FMAs per ray), the fraction of this machine's FMA peak in the
bench's dtype (the float32 peak and the core clock that checks it are measured in the same
run, :mod:`.machine`; float64 has half the lanes), the speed-ups over the seed thesis's
``table`` form, over the lentil-style ``monomial`` form and over the baselines
(:mod:`.baselines`), the kernel's max and RMS sensor error against the exact tracer in
pixels, its terms, the compile time of its unit, and the cost of the row-major Python entry
point (``Module.evaluate`` on (N, n_inputs) float64 rays against zero-copy
``Module.evaluate_soa``).

Every ratio compares numbers taken in this run, so they hold on a noisy machine.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..accuracy import ACCURACY_SEED, sensor_error
from ..build import build, compile_seconds
from ..codegen import FORMS as FORM_TABLE
from ..codegen import generate, lower
from ..domain import landing_samples
from ..errors import OptionError
from ..ghosts import enumerate_ghosts, path_transmission
from ..lens.model import Lens
from ..poly.basis import monomial_exponents
from ..poly.system import PolySystem
from .baselines import measure_baselines
from .machine import machine_record
from .sweep import SweepRow
from .timing import bench_inputs, median, wall_ns

__all__ = ["FORMS", "BenchReport", "BenchRow", "brightest_ghost", "dense_system",
           "run_bench"]

FORMS = tuple(FORM_TABLE)
PEAK_REPEATS, PEAK_ITERATIONS = 41, 100_000
CLOCK_ITERATIONS = 300_000  # 3 M additions, about a millisecond like one peak run


def _measure_peak(native, peaks: list, clocks: list) -> None:
    """Add short runs of the FMA peak loop and of the clock chain to ``peaks``, ``clocks``."""
    peaks.extend(native.fma_peak(PEAK_REPEATS, PEAK_ITERATIONS))
    clocks.extend(native.core_clock(PEAK_REPEATS, CLOCK_ITERATIONS))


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
    speedup_vs_monomial: float | None = None
    numba_ns_per_ray: float | None = None
    speedup_vs_numba: float | None = None
    trace_ns_per_ray: float | None = None
    evaluate_ns_per_ray: float | None = None
    evaluate_soa_ns_per_ray: float | None = None
    aos_overhead_ns_per_ray: float | None = None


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


@dataclass(frozen=True)
class _Timing:
    """One kernel's measurements."""

    label: str
    system: PolySystem
    form: str
    batch: dict
    scalar: float
    fidelity: tuple
    evaluate: float
    evaluate_soa: float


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


# kernels ------------------------------------------------------------------------------------
def _batch_size(module, index: int, soa: np.ndarray, out: np.ndarray, rays: int) -> int:
    """Rays per timed batch: ``rays``, fewer for slow kernels (about 20 ms a run at most)."""
    probe = min(rays, 1024)
    ns = median(module.native.time_batch(index, np.ascontiguousarray(soa[:, :probe]),
                                          np.ascontiguousarray(out[:, :probe]), 3, 1))
    return int(min(rays, max(probe, 2e7 / max(ns, 1e-3))) // 64 * 64)


def _fidelity(module, name: str, system: PolySystem, lens, samples: int):
    if lens is None or system.info.lens is None:
        return None, None
    data = landing_samples(lens, system.info.ghost, system.info.wavelength_nm, samples,
                           ACCURACY_SEED)
    inputs = data.inputs[:, :system.n_inputs]
    err = sensor_error(system, inputs, data.exact, outputs=module.evaluate(name, inputs))
    pixel = lens.sensor.pixel_mm
    return float(err.max() / pixel), float(np.sqrt(np.mean(err**2)) / pixel)


def _time_kernel(module, label: str, system: PolySystem, lens, form: str, x: np.ndarray,
                 threads: Sequence[int], repeats: int, samples: int) -> _Timing:
    """Batch (per thread count), scalar and Python-entry timings of one kernel."""
    name = f"{label}_{form}"
    index = module.kernel(name).index
    dtype = module.kernel(name).numpy_dtype
    soa = np.ascontiguousarray(x.T, dtype=dtype)
    out = np.empty((system.n_outputs, len(x)), dtype=dtype)
    n = _batch_size(module, index, soa, out, len(x))
    soa_n = np.ascontiguousarray(soa[:, :n])
    out_n = np.empty((system.n_outputs, n), dtype=dtype)
    batch = {t: median(module.native.time_batch(index, soa_n, out_n, repeats, t))
             for t in threads}
    n_scalar = min(len(x), 4096)
    aos = np.ascontiguousarray(x[:n_scalar], dtype=dtype)
    aos_out = np.empty((n_scalar, system.n_outputs), dtype)
    scalar = median(module.native.time_scalar(index, aos, aos_out, repeats))
    rows = np.ascontiguousarray(x[:n])  # the best of the repeats: their difference is small
    evaluate = wall_ns(lambda: module.evaluate(name, rows), n, repeats, min)
    evaluate_soa = wall_ns(lambda: module.evaluate_soa(name, soa_n, out_n), n, repeats, min)
    return _Timing(label, system, form, batch, scalar,
                   _fidelity(module, name, system, lens, samples), evaluate, evaluate_soa)


def _check(forms: Sequence[str], rays: int, repeats: int) -> None:
    for form in forms:
        if form not in FORMS:
            raise OptionError(f"unknown form {form!r}; accepted: {', '.join(FORMS)}")
    if rays < 256 or repeats < 1:
        raise OptionError("bench needs rays >= 256 and repeats >= 1")


def _ratio(reference: float | None, ns: float) -> float | None:
    return None if reference is None else reference / ns


def _rows(timings: list[_Timing], baselines: dict, dtype: str, peak: float,
          compile_s: dict) -> list[BenchRow]:
    by = {(m.label, m.form, t): ns for m in timings for t, ns in m.batch.items()}
    rows = []
    for m in timings:
        cost = lower(m.system, m.form).cost
        base = baselines[m.label]
        for t, ns in m.batch.items():
            rows.append(BenchRow(
                system=m.label, degree=m.system.degree, form=m.form, dtype=dtype, threads=t,
                terms=m.system.terms, ns_per_ray=ns, rays_per_s=1e9 / ns,
                scalar_ns_per_ray=m.scalar, numpy_ns_per_ray=base.numpy, muls=cost.muls,
                adds=cost.adds, fmas=cost.fmas,
                fma_peak_fraction=(cost.muls + cost.adds + cost.fmas) / ns / (peak * t),
                speedup_vs_table=_ratio(by.get((m.label, "table", t)), ns),
                speedup_vs_numpy=base.numpy / ns, max_error_px=m.fidelity[0],
                rms_error_px=m.fidelity[1], compile_s=compile_s.get(f"{m.label}_{m.form}"),
                speedup_vs_monomial=_ratio(by.get((m.label, "monomial", t)), ns),
                numba_ns_per_ray=base.numba, speedup_vs_numba=_ratio(base.numba, ns),
                trace_ns_per_ray=base.trace, evaluate_ns_per_ray=m.evaluate,
                evaluate_soa_ns_per_ray=m.evaluate_soa,
                aos_overhead_ns_per_ray=m.evaluate - m.evaluate_soa))
    return rows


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
    _check(forms, rays, repeats)
    say = progress or (lambda text: None)
    named = {f"{label}_{form}": system for label, system, _ in systems for form in forms}
    form_of = {f"{label}_{form}": form for label, _, _ in systems for form in forms}
    say(f"building {len(named)} kernels")
    sources = generate(named, form=form_of, dtype=dtype)
    module = build(sources)
    unit_s = compile_seconds(sources)
    compile_s = {k.name: unit_s.get(f"{k.unit}.cpp") for k in sources.kernels}
    peaks: list = []
    clocks: list = []
    _measure_peak(module.native, peaks, clocks)
    timings, baselines = [], {}
    for label, system, lens in systems:
        say(f"timing {label}")
        x = bench_inputs(system, lens, rays)
        baselines[label] = measure_baselines(
            system, lens, x, np.ascontiguousarray(x.T, dtype=dtype), dtype, repeats)
        timings.extend(_time_kernel(module, label, system, lens, form, x, threads, repeats,
                                    accuracy_samples) for form in forms)
        _measure_peak(module.native, peaks, clocks)
    machine = machine_record(module, peaks, dtype, clocks)
    peak = machine["fma_peak_dtype_gfma_per_s_per_core"]
    return BenchReport(lens=None, machine=machine,
                       rows=tuple(_rows(timings, baselines, dtype, peak, compile_s)))
