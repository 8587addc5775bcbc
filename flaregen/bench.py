"""Benchmark: the generated variants' speed and fidelity against the strongest alternatives.

Takes systems to time (by default a lens's brightest 2-bounce ghost at each degree, and a
dense degree-5, 5-input, 4-output system like the architecture's independent experiment),
forms, a dtype and thread counts; returns a :class:`BenchReport`:

- per (system, form, threads): ns per ray and rays per second of batch evaluation (median of
  repeated runs after a warm-up, timed in C++), ns per ray of per-ray (scalar) calls on the
  same inputs, the cost model (multiplies, additions, FMAs per ray), the fraction of this
  machine's FMA peak in the bench's dtype (the float32 peak is measured in the same run by a
  16-chain FMA loop; float64 has half the lanes), the speed-ups over the seed's ``table``
  form, over the lentil-style ``monomial`` form and over the baselines below, the kernel's
  max and RMS sensor error against the exact tracer in pixels, its terms, the compile time of
  its translation unit, and the cost of the row-major Python entry point: ``Module.evaluate``
  on (N, n_inputs) float64 rays against zero-copy ``Module.evaluate_soa``;
- per system, the baselines, timed on the same rays: NumPy (``PolySystem.evaluate``, the
  monomial-chain + GEMM fast path, in the bench's dtype), numba (``@njit(fastmath=True)``
  nested Horner, one thread; only when numba is installed) and the exact tracer
  (``flaregen.trace``, float64; lens systems only);
- a pruning sweep (the seed's figure 14): for ``bound`` and ``budget`` levels, the time of the
  very Horner kernel the renderer uses (rim outputs included, compiled once) against the
  L-infinity difference of a small ghost render to the all-terms render (same seed and
  samples), with the measured max error.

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
from .build.cache import Cache
from .build.compiler import find_compiler, portable_flags, requested_flags
from .codegen import FORMS as FORM_TABLE
from .codegen import generate, ir, lower
from .domain import landing_samples, sample_domain
from .errors import OptionError
from .ghosts import enumerate_ghosts, path_transmission
from .kernels import lens_kernels
from .lens.model import Lens
from .poly.basis import monomial_exponents
from .poly.system import PolySystem
from .trace import trace

__all__ = ["BenchReport", "BenchRow", "SweepRow", "brightest_ghost", "dense_system",
           "machine_record", "numba_kernel", "run_bench", "run_sweep"]

FORMS = tuple(FORM_TABLE)
PEAK_REPEATS, PEAK_ITERATIONS = 41, 100_000
NUMPY_RAYS = 16384
TRACE_RAYS = 8192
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
    speedup_vs_monomial: float | None = None
    numba_ns_per_ray: float | None = None
    speedup_vs_numba: float | None = None
    trace_ns_per_ray: float | None = None
    evaluate_ns_per_ray: float | None = None
    evaluate_soa_ns_per_ray: float | None = None
    aos_overhead_ns_per_ray: float | None = None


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


@dataclass(frozen=True)
class _Baselines:
    """One system's alternatives, ns per ray (None: not measured)."""

    numpy: float
    numba: float | None
    trace: float | None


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


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def _wall_ns(fn: Callable[[], object], n: int, repeats: int, pick=_median) -> float:
    """Wall time per ray of ``fn()`` over ``n`` rays (``pick`` of the repeats, median by
    default), after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e9 / n)
    return float(pick(times))


# baselines ----------------------------------------------------------------------------------
def _py_expr(node, dtype: str) -> str:
    """Python text of an IR expression of the straight-line forms (for numba)."""
    if isinstance(node, ir.Var):
        return node.name
    if isinstance(node, ir.Coef):
        return f"c{node.index}"
    if isinstance(node, ir.Num):
        return f"np.{dtype}({float(node.value)!r})"
    if isinstance(node, ir.Index) and node.array == "in" and isinstance(node.index, ir.Int):
        return f"x{node.index.value}[r]"
    if isinstance(node, ir.Mul):
        return f"({_py_expr(node.a, dtype)} * {_py_expr(node.b, dtype)})"
    if isinstance(node, ir.Add):
        return f"({_py_expr(node.a, dtype)} + {_py_expr(node.b, dtype)})"
    if isinstance(node, ir.Fma):
        return (f"({_py_expr(node.a, dtype)} * {_py_expr(node.b, dtype)} + "
                f"{_py_expr(node.c, dtype)})")
    raise TypeError(f"no Python form of IR node {node!r}")


def _py_loop_source(lowered, n_inputs: int, n_outputs: int, dtype: str) -> str:
    """``def kernel(X, Y, C)``: the lowered statements in a loop over the rays r of
    (inputs, N) ``X`` into (outputs, N) ``Y``. Rows and coefficients are bound to locals
    before the loop, so that LLVM sees unit-stride arrays and invariant coefficients (4x
    faster than indexing the 2-D arrays and ``C`` in the loop, measured)."""
    lines = ["def kernel(X, Y, C):"]
    lines += [f"    x{v} = X[{v}]" for v in range(n_inputs)]
    lines += [f"    y{k} = Y[{k}]" for k in range(n_outputs)]
    lines += [f"    c{i} = C[{i}]" for i in range(len(lowered.coefficients))]
    lines.append("    for r in range(X.shape[1]):")
    for s in lowered.statements:
        if isinstance(s, ir.Let):
            lines.append(f"        {s.name} = {_py_expr(s.expr, dtype)}")
        elif isinstance(s, ir.Out):
            lines.append(f"        y{s.index}[r] = {_py_expr(s.expr, dtype)}")
        else:
            raise TypeError(f"no Python form of IR statement {s!r}")
    return "\n".join(lines) + "\n"


def numba_kernel(system: PolySystem, dtype: str):
    """``kernel(X, Y, C)`` over (n_inputs, N) -> (n_outputs, N) arrays, nested Horner compiled
    by numba with ``fastmath``, and its coefficients ``C``; None when numba is not installed."""
    try:
        import numba
    except ImportError:
        return None
    lowered = lower(system, "horner")
    source = _py_loop_source(lowered, system.n_inputs, system.n_outputs, dtype)
    namespace = {"np": np}
    exec(compile(source, f"<numba horner of {system!r}>", "exec"), namespace)
    kernel = numba.njit(fastmath=True)(namespace["kernel"])
    return kernel, lowered.coefficients.astype(dtype)


def _numba_ns(system: PolySystem, soa: np.ndarray, dtype: str, repeats: int) -> float | None:
    made = numba_kernel(system, dtype)
    if made is None:
        return None
    kernel, coefs = made
    out = np.empty((system.n_outputs, soa.shape[1]), dtype=soa.dtype)
    return _wall_ns(lambda: kernel(soa, out, coefs), soa.shape[1], repeats)


def _trace_ns(system: PolySystem, lens: Lens | None, x: np.ndarray,
              repeats: int) -> float | None:
    """The exact tracer on the same rays (lens systems of inputs x, y, dx, dy [, lambda])."""
    if lens is None or system.info.lens is None or system.inputs[:4] != ("x", "y", "dx", "dy"):
        return None
    wl = system.info.wavelength_nm
    if wl is None:
        wl = x[:, system.inputs.index("lambda")]
    rays = np.ascontiguousarray(x[:, :4])
    return _wall_ns(lambda: trace(lens, rays, wl, ghost=system.info.ghost), len(rays), repeats)


def _baselines(system: PolySystem, lens, x: np.ndarray, soa: np.ndarray, dtype: str,
               repeats: int) -> _Baselines:
    xn = x[:NUMPY_RAYS]
    numpy_ns = _wall_ns(lambda: system.evaluate(xn, dtype), len(xn), repeats)
    return _Baselines(numpy=numpy_ns, numba=_numba_ns(system, soa, dtype, repeats),
                      trace=_trace_ns(system, lens, x[:TRACE_RAYS], repeats))


# kernels ------------------------------------------------------------------------------------
def _batch_size(module, index: int, soa: np.ndarray, out: np.ndarray, rays: int) -> int:
    """Rays per timed batch: ``rays``, fewer for slow kernels (about 20 ms a run at most)."""
    probe = min(rays, 1024)
    ns = _median(module.native.time_batch(index, np.ascontiguousarray(soa[:, :probe]),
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


def _inputs(system: PolySystem, lens, n: int) -> np.ndarray:
    rng = np.random.default_rng(11)
    if lens is not None and system.inputs[:4] == ("x", "y", "dx", "dy"):
        x = sample_domain(lens, n, rng, spectral="lambda" in system.inputs)
        return x[:, :system.n_inputs]
    return rng.uniform(-1.0, 1.0, (n, system.n_inputs))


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
    batch = {t: _median(module.native.time_batch(index, soa_n, out_n, repeats, t))
             for t in threads}
    n_scalar = min(len(x), 4096)
    aos = np.ascontiguousarray(x[:n_scalar], dtype=dtype)
    aos_out = np.empty((n_scalar, system.n_outputs), dtype)
    scalar = _median(module.native.time_scalar(index, aos, aos_out, repeats))
    rows = np.ascontiguousarray(x[:n])  # the best of the repeats: their difference is small
    evaluate = _wall_ns(lambda: module.evaluate(name, rows), n, repeats, min)
    evaluate_soa = _wall_ns(lambda: module.evaluate_soa(name, soa_n, out_n), n, repeats, min)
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
    peaks = list(module.native.fma_peak(PEAK_REPEATS, PEAK_ITERATIONS))
    timings, baselines = [], {}
    for label, system, lens in systems:
        say(f"timing {label}")
        x = _inputs(system, lens, rays)
        baselines[label] = _baselines(system, lens, x, np.ascontiguousarray(x.T, dtype=dtype),
                                      dtype, repeats)
        timings.extend(_time_kernel(module, label, system, lens, form, x, threads, repeats,
                                    accuracy_samples) for form in forms)
        peaks.extend(module.native.fma_peak(PEAK_REPEATS, PEAK_ITERATIONS))
    machine = machine_record(module, peaks, dtype)
    peak = machine["fma_peak_dtype_gfma_per_s_per_core"]
    return BenchReport(lens=None, machine=machine,
                       rows=tuple(_rows(timings, baselines, dtype, peak, compile_s)))


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine() or "unknown"


def _numba_version() -> str | None:
    try:
        import numba
    except ImportError:
        return None
    return numba.__version__


def machine_record(module, peaks: Sequence[float], dtype: str) -> dict:
    """What the timings depend on: CPU, measured FMA peak, compiler and the flags it was
    given (from the module's build manifest; else as the build stage chooses them)."""
    compiler = find_compiler()
    requested = requested_flags(None).flags
    manifest = Cache().manifest(module.key) or {}
    flags = manifest.get("flags") or list(portable_flags(compiler, requested))
    peak = max(peaks)
    return {"cpu_model": _cpu_model(), "cores": os.cpu_count(),
            "fma_peak_gfma_per_s_per_core": peak,
            "fma_peak_dtype_gfma_per_s_per_core": peak * 4 / np.dtype(dtype).itemsize,
            "fma_peak_median_run": _median(peaks), "fma_peak_runs": len(peaks),
            "compiler_argv": list(compiler.argv), "compiler_version": compiler.version,
            "compiler_flags": list(flags), "compiler_flags_requested": list(requested),
            "compiler_flags_source": "build manifest" if manifest.get("flags")
            else "flaregen.build.compiler", "numpy": np.__version__,
            "numba": _numba_version()}


# pruning sweep ------------------------------------------------------------------------------
def _max_error_px(system: PolySystem, lens: Lens, ghost) -> float:
    data = landing_samples(lens, ghost, 550.0, 5000, ACCURACY_SEED)
    return float(sensor_error(system, data.inputs, data.exact).max() / lens.sensor.pixel_mm)


def _render_kernel(lens: Lens, ghost, degree: int, dtype: str, passes: tuple[str, ...]):
    """The module, kernel name and system that a one-wavelength, ghost-only render with
    ``passes`` uses (same systems, rim outputs included, same sources: one compile)."""
    systems = lens_kernels(lens, degree=degree, wavelengths=1, prune=list(passes),
                           layout="baked", primary=False, ghosts=[ghost])
    (name, system), = systems.items()
    return build(generate(systems, form="horner", dtype=dtype)), name, system


def run_sweep(lens: Lens, ghost, degree: int, dtype: str = "float32", rays: int = 1 << 16,
              repeats: int = 7, levels=SWEEP_LEVELS, samples: int = 400_000,
              progress: Callable[[str], None] | None = None) -> tuple[SweepRow, ...]:
    """The seed's figure 14: Horner kernel time against the image L-infinity difference to
    the all-terms render, for pruning levels of ``bound`` and ``budget``."""
    from .render import PointLight, render_scene

    say = progress or (lambda text: None)
    theta = 0.4 * lens.field_angle_deg / math.sqrt(2.0)
    light = PointLight(theta, theta)
    # the whole pupil is sampled so that every level draws the same rays (the pre-pass would
    # keep slightly different cells for each kernel): the difference is the polynomials' alone;
    # normal-incidence coatings, so that the render uses exactly the timed kernel
    options = {"fresnel": "normal", "width": 192, "height": 108, "wavelengths": 1,
               "samples": samples, "ghosts_only": True, "ghosts": (tuple(ghost),), "degree": degree,
               "dtype": dtype, "form": "horner", "layout": "baked", "restrict_pupil": False,
               "method": "splat"}
    x = None
    results = []
    for method, level in (("none", "-"), *levels):
        passes = () if method == "none" else (f"{method}:{level}",)
        say(f"sweep: {method}:{level}")
        module, name, system = _render_kernel(lens, ghost, degree, dtype, passes)
        if x is None:
            x = _inputs(system, lens, rays)
        soa = np.ascontiguousarray(x.T, dtype=dtype)
        out = np.empty((system.n_outputs, rays), dtype=dtype)
        ns = _median(module.native.time_batch(module.kernel(name).index, soa, out, repeats, 1))
        image = render_scene(lens, light, prune=passes, **options).image
        results.append((method, level, system, ns, image))
    return _sweep_rows(results, lens, ghost)


def _sweep_rows(results: list, lens: Lens, ghost) -> tuple[SweepRow, ...]:
    from .render import compare_images

    _, _, _, base_ns, reference = results[0]
    rows = []
    for method, level, system, ns, image in results:
        metrics = compare_images(image, reference)
        rows.append(SweepRow(method=method, level=level, terms=system.terms, ns_per_ray=ns,
                             speedup=base_ns / ns,
                             max_error_px=_max_error_px(system, lens, ghost),
                             image_linf=metrics.linf,
                             image_linf_relative=metrics.linf / max(metrics.reference_max,
                                                                    1e-300)))
    return tuple(rows)
