"""``flaregen bench [LENS]``: speed and fidelity of the generated variants, side by side."""

from __future__ import annotations

import sys
from dataclasses import asdict

from ..bench.kernels import best_rows, brightest_ghost, dense_system, run_bench
from ..bench.machine import write_json
from ..bench.sweep import run_sweep
from ..errors import OptionError
from ..lens import load_lens
from ..lens.adjust import adjusted
from ..passes import apply_passes
from ..path import validate_reflections
from ..poly.transfer import ghost_system
from ..settings import OPTIONS, add_options

__all__ = ["register"]


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _print_machine(m: dict) -> None:
    print(f"CPU: {m['cpu_model']}, {m['cores']} cores; measured FMA peak "
          f"{m['fma_peak_gfma_per_s_per_core']:.1f} G FMA/s per core (float32, "
          f"{m['fma_peak_chains']} chains of {m['fma_peak_lanes']} lanes); clock "
          f"{m['core_clock_ghz']:.2f} GHz (integer add chain): {m['fma_per_cycle']:.2f} FMA "
          f"lanes per cycle, {100 * m['fma_peak_agreement']:.1f} % of two FMA pipes")
    print(f"compiler: {' '.join(m['compiler_argv'])} ({m['compiler_version']})")
    print(f"flags ({m['compiler_flags_source']}): {' '.join(m['compiler_flags'])}")


def _print_baselines(report) -> None:
    print("baselines, ns/ray (one thread; NumPy = PolySystem.evaluate, chain + GEMM; numba = "
          "@njit(fastmath) textbook Horner, median [quartiles]; trace = exact tracer, float64)")
    print(f"{'system':>10} {'deg':>3} {'NumPy':>9} {'numba':>9} {'[q1, q3]':>15} {'trace':>9}")
    seen = set()
    for r in report.rows:
        if r.system not in seen:
            seen.add(r.system)
            spread = ("-" if r.numba_q1 is None else f"[{r.numba_q1:.2f}, {r.numba_q3:.2f}]")
            print(f"{r.system:>10} {r.degree:3d} {r.numpy_ns_per_ray:9.1f} "
                  f"{_fmt(r.numba_ns_per_ray, '9.2f')} {spread:>15} "
                  f"{_fmt(r.trace_ns_per_ray, '9.0f')}")


def _print_best(report) -> None:
    print("fastest straight-line form per system, one thread (x numba: textbook Horner; "
          "x numba same: numba compiling that form's lowering)")
    print(f"{'system':>10} {'deg':>3} {'form':>9} {'ns/ray':>8} {'[q1, q3]':>15} "
          f"{'x numba':>7} {'x numba same':>12} {'x mono':>6}")
    for r in best_rows(report.rows):
        print(f"{r.system:>10} {r.degree:3d} {r.form:>9} {r.ns_per_ray:8.2f} "
              f"{f'[{r.ns_per_ray_q1:.2f}, {r.ns_per_ray_q3:.2f}]':>15} "
              f"{_fmt(r.speedup_vs_numba, '7.2f')} {_fmt(r.speedup_vs_numba_form, '12.2f')} "
              f"{_fmt(r.speedup_vs_monomial, '6.2f')}")


def _print_rows(report) -> None:
    print(f"{'system':>10} {'deg':>3} {'form':>8} {'thr':>3} {'terms':>5} {'ns/ray':>8} "
          f"{'scalar':>7} {'aos+':>6} {'mul':>5} {'fma':>5} {'peak':>6} {'xtable':>7} "
          f"{'xmono':>6} {'xgemm':>7} {'xnumba':>6} {'max px':>7} {'comp s':>6}")
    for r in report.rows:
        print(f"{r.system:>10} {r.degree:3d} {r.form:>8} {r.threads:3d} {r.terms:5d} "
              f"{r.ns_per_ray:8.2f} {r.scalar_ns_per_ray:7.1f} "
              f"{_fmt(r.aos_overhead_ns_per_ray, '6.1f')} {r.muls + r.adds:5d} {r.fmas:5d} "
              f"{100 * r.fma_peak_fraction:5.1f}% {_fmt(r.speedup_vs_table, '7.1f')} "
              f"{_fmt(r.speedup_vs_monomial, '6.2f')} {r.speedup_vs_numpy:7.1f} "
              f"{_fmt(r.speedup_vs_numba, '6.2f')} {_fmt(r.max_error_px, '7.3f')} "
              f"{_fmt(r.compile_s, '6.2f')}")


def _print(report, sweep) -> None:
    _print_machine(report.machine)
    _print_baselines(report)
    print("kernels (aos+ = Module.evaluate on row-major float64 rays minus evaluate_soa, "
          "ns/ray; x = speed-up over table, monomial, NumPy GEMM, numba)")
    _print_rows(report)
    _print_best(report)
    if sweep:
        print("pruning sweep (Horner, one thread, the rendered kernels with their rim "
              "outputs): time vs image L-infinity to all terms")
        print(f"{'pass':>16} {'terms':>6} {'ns/ray':>8} {'speedup':>8} {'max px':>8} "
              f"{'Linf':>10} {'Linf rel':>9}")
        for s in sweep:
            print(f"{s.method + ':' + s.level:>16} {s.terms:6d} {s.ns_per_ray:8.2f} "
                  f"{s.speedup:8.2f} {s.max_error_px:8.3f} {s.image_linf:10.3g} "
                  f"{s.image_linf_relative:9.4f}")


def _plot(report, sweep, path: str) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise OptionError("--plot needs matplotlib: pip install 'flaregen[plot]'") from None
    fig, axes = plt.subplots(1, 2 if sweep else 1, figsize=(11 if sweep else 6, 4),
                             squeeze=False)
    ax = axes[0][0]
    for form in sorted({r.form for r in report.rows}):
        pts = sorted((r.degree, r.ns_per_ray) for r in report.rows
                     if r.form == form and r.threads == 1 and r.system.startswith("ghost"))
        if pts:
            ax.plot(*zip(*pts, strict=True), marker="o", label=form)
    ax.set_yscale("log")
    ax.set_xlabel("degree")
    ax.set_ylabel("ns per ray (batch, 1 thread)")
    ax.legend()
    if sweep:
        ax = axes[0][1]
        for method in ("bound", "budget"):
            pts = [(s.ns_per_ray, s.image_linf_relative) for s in sweep if s.method == method]
            if pts:
                ax.plot(*zip(*pts, strict=True), marker="o", label=method)
        ax.set_xlabel("ns per ray")
        ax.set_ylabel("image L-infinity / max (vs all terms)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _render_bench(args) -> int:
    from ..bench.render import run_render_bench
    from ..render.default_source import DEFAULT_LIGHT, DEFAULT_SCENE

    scene = {k: v for k, v in DEFAULT_SCENE.items() if k != "lens"}
    width = args.width or OPTIONS["bench_width"].default
    options = {**scene, "width": width, "height": round(width * 9 / 16)}
    say = (lambda text: print(f"bench: {text}", file=sys.stderr)) if not args.quiet else None
    r = run_render_bench(DEFAULT_SCENE["lens"], DEFAULT_LIGHT, options, repeats=args.repeats,
                         progress=say)
    print(f"default scene at {r.width}x{r.height}, {r.paths} paths x {r.wavelengths} "
          "wavelengths, warm kernels")
    print(f"raster: {r.raster_seconds:.2f} s (median of {args.repeats}); native "
          f"{r.raster_native_seconds:.2f} s: grid evaluation {r.raster_kernel_seconds:.2f} s, "
          f"rasterisation {r.raster_raster_seconds:.2f} s, accumulation "
          f"{r.raster_accumulate_seconds:.2f} s (thread-seconds); {r.raster_pixels} covered "
          f"pixels, {r.raster_ns_per_pixel:.1f} ns per covered pixel; noise <= "
          f"{r.raster_noise:.4f}")
    print(f"splat: {r.splat_samples} samples: {r.splat_seconds:.2f} s, noise "
          f"{r.splat_noise:.4f}; to reach noise {r.target_noise:.4f} it needs about "
          f"{r.splat_samples_at_target:.3g} samples and {r.splat_seconds_at_target:.1f} s "
          f"(extrapolated): raster is {r.speedup_at_equal_noise:.0f}x faster at equal noise")
    print(f"exact: {r.exact_seconds:.2f} s (native {r.exact_native_seconds:.2f} s), "
          f"{r.exact_over_poly:.1f}x the raster render; kernels against it: cosine "
          f"{r.exact_cosine:.6f}, energy {r.exact_energy_ratio:.5f}")
    if args.json:
        write_json(args.json, {"scene": {"lens": DEFAULT_SCENE["lens"],
                                         "light": asdict(DEFAULT_LIGHT), **options},
                               "repeats": args.repeats, "render": r.as_dict()},
                   command=args.argv)
        print(f"wrote {args.json}")
    return 0


def _frames_bench(args) -> int:
    from ..bench.frames import run_frames_bench

    say = (lambda text: print(f"bench: {text}", file=sys.stderr)) if not args.quiet else None
    threads = args.threads[-1] if args.threads else None
    r = run_frames_bench(args.frames, args.width or 960, threads=threads, progress=say)
    parts = ", ".join(f"{k.removesuffix('_seconds')} {v:.1f}"
                      for k, v in r.native_thread_ms.items())
    print(f"default scene at {r.width}x{r.height}, {r.paths} paths x {r.wavelengths} "
          f"wavelengths, {r.frames} frames of a moving light in one session, {r.threads} "
          f"threads (load average {r.load_average[0]:.1f} before, {r.load_average[1]:.1f} "
          "after)")
    print(f"{r.ms_per_frame:.1f} ms per frame (median; first frame with setup "
          f"{r.first_frame_ms:.0f} ms): Python {r.python_ms:.1f} ms, native {r.native_ms:.1f} "
          f"ms; native thread-ms: {parts}; process CPU {r.cpu_ms:.1f} ms; busiest thread "
          f"{r.balance:.3f} x the mean; {r.triangles} triangles, {r.pixels} covered "
          "pixel-wavelengths")
    print(f"a frame against render_scene of the same settings: cosine {r.check_cosine:.7f}, "
          f"energy {r.check_energy_ratio:.6f}")
    if args.json:
        print(f"wrote {write_json(args.json, r.as_dict(), command=args.argv)}")
    return 0


RENDER_CASES = (
    ("default", ()),
    ("doublet", ("--lens", "doublet", "--light", "5,2.5")),
    ("double Gauss f/2", ("--lens", "double-gauss", "--light", "6,3", "--blades", "6")),
    ("double Gauss 4-bounce top:50", ("--lens", "double-gauss", "--light", "6,3", "--blades",
                                      "6", "--bounces", "4", "--ghosts", "top:50")),
)


def _build_bench(args, say) -> int:
    from ..bench.builds import render_runs

    cases = [(label, (*case, "--width", str(args.width))) for label, case in RENDER_CASES]
    runs = render_runs(cases, cold=args.repeats_cold, warm=args.repeats_cold, say=say)
    print("flaregen render, wall seconds (cold: fresh FLAREGEN_CACHE per run, ABI stamp "
          "included; compiler CPU-s of the cold runs, median)")
    print(f"{'case':>30} {'cold':>7} {'(runs)':>22} {'warm':>6} {'units':>6} {'registry':>8} "
          f"{'stamp':>8} {'link':>5} {'all':>6}")
    for run in runs:
        cpu = {k: run.median([c[k] for c in run.compile_cpu]) or 0.0
               for k in ("units", "registry", "stamp", "link", "other")}
        total = run.median([sum(c.values()) for c in run.compile_cpu]) or 0.0
        print(f"{run.label:>30} {run.median(run.cold_s):7.1f} "
              f"{' '.join(f'{t:.1f}' for t in run.cold_s):>22} {run.median(run.warm_s):6.2f} "
              f"{cpu['units']:6.1f} {cpu['registry']:8.1f} {cpu['stamp']:8.1f} "
              f"{cpu['link']:5.1f} {total:6.1f}")
    if args.json:
        write_json(args.json, {"width": args.width, "repeats": args.repeats_cold,
                               "runs": [asdict(run) for run in runs]},
                   command=args.argv)
        print(f"wrote {args.json}")
    return 0


def _bench(args) -> int:
    from .render_commands import check_output_path

    for flag, value, suffix in (("--json", args.json, ".json"), ("--plot", args.plot, ".png")):
        if value is not None:  # checked before the benchmark runs, not after
            check_output_path(value, flag, suffix)
    if args.render:
        return _render_bench(args)
    if args.frames is not None:
        return _frames_bench(args)
    say = (lambda text: print(f"bench: {text}", file=sys.stderr)) if not args.quiet else None
    if args.build:
        return _build_bench(args, say)
    lens = adjusted(load_lens(args.lens), args.fstop, args.focus)
    ghost = brightest_ghost(lens) if args.ghost is None else validate_reflections(lens,
                                                                                  args.ghost)
    say = (lambda text: print(f"bench: {text}", file=sys.stderr)) if not args.quiet else None
    systems = []
    for degree in args.degree:
        system = ghost_system(lens, ghost, degree)
        if args.prune:
            system = apply_passes(system, args.prune, lens=lens)
        systems.append((f"ghost{degree}", system, lens))
    if not args.no_dense:
        systems.append(("dense5x4", dense_system(), None))
    report = run_bench(systems, forms=args.forms, dtype=args.dtype, threads=args.threads,
                       rays=args.rays, repeats=args.repeats, progress=say)
    sweep = ()
    if not args.no_sweep:
        degree = 5 if 5 in args.degree else args.degree[0]
        sweep = run_sweep(lens, ghost, degree, dtype=args.dtype, rays=args.rays,
                          repeats=args.repeats, progress=say)
    report = type(report)(lens=lens.name, machine=report.machine, rows=report.rows,
                          sweep=sweep, settings={"ghost": list(ghost), "degrees": args.degree,
                                                 "forms": args.forms, "dtype": args.dtype,
                                                 "threads": args.threads, "rays": args.rays,
                                                 "repeats": args.repeats,
                                                 "prune": args.prune or []})
    print(f"{lens.name}: ghost {ghost} at 550 nm; dense5x4 = dense degree-5, 5-input, "
          "4-output system")
    _print(report, sweep)
    if args.json:
        write_json(args.json, report.as_dict(), command=args.argv)
        print(f"wrote {args.json}")
    if args.plot:
        _plot(report, sweep, args.plot)
        print(f"wrote {args.plot}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("bench", help="compare the generated kernels' speed and fidelity")
    p.add_argument("lens", nargs="?", default="doublet", help="lens (default: doublet)")
    add_options(p, ("bench_degrees", "forms", "dtype", "bench_threads", "ghost", "rays",
                    "repeats"), defaults=True)
    add_options(p, ("prune", "no_sweep", "no_dense", "json", "plot", "quiet", "fstop", "focus",
                    "bench_render", "bench_frames", "bench_width", "bench_build"))
    add_options(p, ("repeats_cold",), defaults=True)
    p.set_defaults(run=_bench)
