"""``flaregen sequence SHOT.toml``: a shot's frames rendered on Dask (see
:mod:`flaregen.sequence`), with progress, a per-frame summary and a contact sheet."""

from __future__ import annotations

from ..errors import FlaregenError
from ..extras import require_extra
from ..sequence import Shot, render_sequence
from ..settings import add_options

__all__ = ["register"]


def _sequence(args) -> int:
    require_extra("farm", "flaregen sequence (frames rendered on Dask)")
    shot = Shot.load(args.shot)
    result = render_sequence(shot, scheduler=args.scheduler, workers=args.workers,
                             modules=args.modules, force=args.force,
                             progress=not args.quiet, raise_on_failure=False)
    print(result.table())
    built = result.client_builds
    print(f"{len(result.rendered)} frames rendered, {len(result.skipped)} skipped (done with "
          f"the same settings), {len(result.failures)} failed, in {result.wall_seconds:.1f} s; "
          f"{result.kernel_sets} kernel set(s): {built['derived']} derived and "
          f"{built['compiled']} compiled in the client, "
          f"{sum(result.worker_builds.values())} builds on the workers")
    if result.contact_sheet is not None:
        print(f"contact sheet: {result.contact_sheet}")
    if result.failures:
        first = min(result.failures)
        raise FlaregenError(f"{len(result.failures)} frame(s) failed; frame {first}: "
                            f"{result.failures[first]}")
    return 0


def _bench(args) -> int:
    from ..bench.machine import write_json
    from ..bench.sequence import bench_sequence
    from .render_commands import check_output_path

    if args.json is not None:
        check_output_path(args.json, "--json", ".json")
    r = bench_sequence(args.frames, args.repeats, args.workers, args.width, args.wavelengths,
                       args.cold)
    print(f"{r['frames']} frames, {r['width']} px wide, {r['wavelengths']} wavelengths, "
          f"medians of {r['repeats']} runs in alternation:")
    print(f"  sequential loop (all cores per frame)   {r['sequential_seconds']:7.2f} s")
    print(f"  sequential loop (one thread per frame)  {r['sequential_one_thread_seconds']:7.2f} s")
    print(f"  local Dask cluster, {r['workers']} workers x 1 thread "
          f"{r['dask_seconds']:7.2f} s  ({r['speedup']:.2f}x the sequential loop; cluster "
          f"start-up {r['cluster_startup_seconds']:.1f} s apart); the frames' own times "
          f"sum to {r['dask_frame_seconds']:.2f} s")
    print(f"  CPU seconds of the frames: {r['cpu_seconds_one_thread_loop']:.2f} s in the "
          f"one-thread loop, {r['cpu_seconds_dask_frames']:.2f} s on the workers")
    print(f"  kernel sets {r['kernel_sets']}; client builds on the first run "
          f"{r['client_builds_first_run']} ({r['build_seconds_first_run']:.1f} s), in the "
          f"whole benchmark {r['client_builds_total']}; worker builds "
          f"{r['worker_builds_first_run']}")
    print("  load average (1 min) before and after: "
          + ", ".join(f"{v:.2f}" for v in r["load_average"]))
    if args.json:
        write_json(args.json, r, command=args.argv)
        print(f"wrote {args.json}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sequence", help="render a shot (a frame sequence described by a TOML "
                                        "file) on a Dask cluster",
                       description="Render every frame of a shot file on Dask: a local "
                       "cluster by default, or the scheduler given by --scheduler. Frames "
                       "already written with the same settings are skipped.")
    p.add_argument("shot", help="the shot file (.toml); see the documentation's 'Shots' tutorial")
    add_options(p, ("scheduler",))
    add_options(p, ("workers", "modules"), defaults=True)
    add_options(p, ("force", "quiet"))
    p.set_defaults(run=_sequence)

    p = sub.add_parser("bench-sequence", help="a shot on the local Dask cluster against a "
                                              "sequential loop, side by side")
    add_options(p, ("frames", "sequence_repeats", "workers", "sequence_width",
                    "sequence_wavelengths"), defaults=True)
    add_options(p, ("cold", "json"))
    p.set_defaults(run=_bench)
