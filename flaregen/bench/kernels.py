"""The kernel benchmark: the generated forms' speed and fidelity against the baselines.

Takes systems to time (by default a lens's brightest 2-bounce ghost at each degree, and a
dense degree-5, 5-input, 4-output system like the architecture's independent experiment),
forms, a dtype and thread counts; returns a :class:`BenchReport`: per (system, form,
threads) ns per ray and rays per second of batch evaluation (timed in C++), ns per ray of
per-ray (scalar) calls on the same inputs, the cost model (multiplies, additions, FMAs per
ray), the fraction of this machine's FMA peak in the bench's dtype (the float32 peak and the
core clock that checks it are measured in the same run, :mod:`.machine`; float64 has half the
lanes), the speed-ups over the seed thesis's ``table`` form, over the lentil-style
``monomial`` form and over the baselines (:mod:`.baselines`; numba also compiling the
``horner`` and ``invariant`` lowerings), the kernel's max and RMS sensor error against the
exact tracer in pixels, its terms, the compile time of its unit, and the cost of the
row-major Python entry point (``Module.evaluate`` on (N, n_inputs) float64 rays against
zero-copy ``Module.evaluate_soa``).

Everything timed for a system (every form at every thread count, the per-ray calls, the
Python entry points and the baselines) runs in interleaved rounds (:mod:`flaregen.rounds`:
one run of each per round, shuffled, ``repeats`` rounds) on the same rays, and each figure is
the median of its runs, with the quartiles beside it: every ratio compares numbers taken side
by side, so they hold on a noisy machine.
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
from ..rounds import interleaved, wall_run
from .baselines import baseline_candidates, baselines_from
from .machine import machine_record
from .sweep import SweepRow
from .timing import bench_inputs

__all__ = ["FORMS", "STRAIGHT_LINE", "BenchReport", "BenchRow", "best_rows", "brightest_ghost",
           "dense_system", "run_bench"]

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
    ns_per_ray_q1: float | None = None  # quartiles of the batch runs (interleaved rounds)
    ns_per_ray_q3: float | None = None
    numba_q1: float | None = None
    numba_q3: float | None = None
    numba_form_ns_per_ray: float | None = None  # numba compiling this form's lowering
    speedup_vs_numba_form: float | None = None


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


def best_rows(rows) -> list[BenchRow]:
    """Per system, the one-thread row of its fastest straight-line form."""
    best: dict = {}
    for r in rows:
        if r.threads == 1 and r.form in STRAIGHT_LINE and (
                r.system not in best or r.ns_per_ray < best[r.system].ns_per_ray):
            best[r.system] = r
    return list(best.values())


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
STRAIGHT_LINE = ("monomial", "shared", "horner", "invariant")
NUMBA_FORMS = ("horner", "invariant")  # numba also compiles these lowerings
SCALAR_RAYS = 4096


def _fidelity(module, name: str, system: PolySystem, lens, samples: int):
    if lens is None or system.info.lens is None:
        return None, None
    data = landing_samples(lens, system.info.ghost, system.info.wavelength_nm, samples,
                           ACCURACY_SEED)
    inputs = data.inputs[:, :system.n_inputs]
    err = sensor_error(system, inputs, data.exact, outputs=module.evaluate(name, inputs))
    pixel = lens.sensor.pixel_mm
    return float(err.max() / pixel), float(np.sqrt(np.mean(err**2)) / pixel)


def _kernel_candidates(module, label: str, system: PolySystem, form: str, x: np.ndarray,
                       threads: Sequence[int]) -> dict:
    """The timed runs of one kernel: batch per thread count, per-ray calls and the Python
    entry points, all on the rays ``x``."""
    name = f"{label}_{form}"
    info = module.kernel(name)
    native, dtype, n = module.native, info.numpy_dtype, len(x)
    soa = np.ascontiguousarray(x.T, dtype=dtype)
    out = np.empty((system.n_outputs, n), dtype=dtype)
    aos = np.ascontiguousarray(x[:SCALAR_RAYS], dtype=dtype)
    aos_out = np.empty((len(aos), system.n_outputs), dtype)
    rows = np.ascontiguousarray(x)
    runs = {("batch", form, t): (lambda t=t: native.time_batch(info.index, soa, out, 1, t)[0])
            for t in threads}
    runs["scalar", form] = lambda: native.time_scalar(info.index, aos, aos_out, 1)[0]
    runs["evaluate", form] = wall_run(lambda: module.evaluate(name, rows), n)
    runs["evaluate_soa", form] = wall_run(lambda: module.evaluate_soa(name, soa, out), n)
    return runs


def _check(forms: Sequence[str], rays: int, repeats: int) -> None:
    for form in forms:
        if form not in FORMS:
            raise OptionError(f"unknown form {form!r}; accepted: {', '.join(FORMS)}")
    if rays < 256 or repeats < 1:
        raise OptionError("bench needs rays >= 256 and repeats >= 1")


def _ratio(reference: float | None, ns: float) -> float | None:
    return None if reference is None else reference / ns


def _rows(label: str, system: PolySystem, spreads: dict, forms, threads, dtype: str,
          peak: float, compile_s: dict, fidelity: dict) -> list[BenchRow]:
    base = baselines_from(spreads, [f for f in NUMBA_FORMS if f in forms])
    rows = []
    for form in forms:
        cost = lower(system, form, dtype).cost
        evaluate = spreads["evaluate", form].median
        evaluate_soa = spreads["evaluate_soa", form].median
        numba_form = base.numba_forms.get(form)
        for t in threads:
            run = spreads["batch", form, t]
            ns = run.median
            table, mono = spreads.get(("batch", "table", t)), spreads.get(("batch", "monomial",
                                                                           t))
            rows.append(BenchRow(
                system=label, degree=system.degree, form=form, dtype=dtype, threads=t,
                terms=system.terms, ns_per_ray=ns, rays_per_s=1e9 / ns,
                scalar_ns_per_ray=spreads["scalar", form].median, numpy_ns_per_ray=base.numpy,
                muls=cost.muls, adds=cost.adds, fmas=cost.fmas,
                fma_peak_fraction=(cost.muls + cost.adds + cost.fmas) / ns / (peak * t),
                speedup_vs_table=None if table is None else table.median / ns,
                speedup_vs_numpy=base.numpy / ns, max_error_px=fidelity[form][0],
                rms_error_px=fidelity[form][1], compile_s=compile_s.get(f"{label}_{form}"),
                speedup_vs_monomial=None if mono is None else mono.median / ns,
                numba_ns_per_ray=None if base.numba is None else base.numba.median,
                speedup_vs_numba=None if base.numba is None else base.numba.median / ns,
                trace_ns_per_ray=base.trace, evaluate_ns_per_ray=evaluate,
                evaluate_soa_ns_per_ray=evaluate_soa,
                aos_overhead_ns_per_ray=evaluate - evaluate_soa,
                ns_per_ray_q1=run.q1, ns_per_ray_q3=run.q3,
                numba_q1=None if base.numba is None else base.numba.q1,
                numba_q3=None if base.numba is None else base.numba.q3,
                numba_form_ns_per_ray=None if numba_form is None else numba_form.median,
                speedup_vs_numba_form=None if numba_form is None else numba_form.median / ns))
    return rows


def run_bench(systems: Sequence[tuple[str, PolySystem, Lens | None]],
              forms: Sequence[str] = FORMS, dtype: str = "float32",
              threads: Sequence[int] = (1,), rays: int = 1 << 16, repeats: int = 7,
              accuracy_samples: int = 5000,
              progress: Callable[[str], None] | None = None) -> BenchReport:
    """Time and check ``systems`` (label, system, lens or None) in every form, ``repeats``
    interleaved rounds per system (see the module docstring).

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
    measured = []
    for label, system, lens in systems:
        say(f"timing {label}")
        x = bench_inputs(system, lens, rays)
        soa = np.ascontiguousarray(x.T, dtype=dtype)
        runs = baseline_candidates(system, lens, x, soa, dtype,
                                   [f for f in NUMBA_FORMS if f in forms])
        for form in forms:
            runs.update(_kernel_candidates(module, label, system, form, x, threads))
        spreads = interleaved(runs, repeats)
        fidelity = {form: _fidelity(module, f"{label}_{form}", system, lens, accuracy_samples)
                    for form in forms}
        measured.append((label, system, spreads, fidelity))
        _measure_peak(module.native, peaks, clocks)
    machine = machine_record(module, peaks, dtype, clocks)
    peak = machine["fma_peak_dtype_gfma_per_s_per_core"]
    rows = [row for label, system, spreads, fidelity in measured
            for row in _rows(label, system, spreads, forms, threads, dtype, peak, compile_s,
                             fidelity)]
    return BenchReport(lens=None, machine=machine, rows=tuple(rows))
