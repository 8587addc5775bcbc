"""Measure a shot on the local Dask cluster against a sequential loop, in one run.

The shot: the default scene (double Gauss at f/11, six blades, mixed coatings, starburst)
with a light sweeping across the frame, ``frames`` frames. Side by side, repeated
``repeats`` times in alternation (medians reported): the sequential loop in this process
(each frame checked, rendered with all cores and written, as a `flaregen render` per frame
does without the process start), the same loop with one thread per frame, and the shot on a
local cluster of ``workers`` processes with one thread each (the cluster's start-up timed
apart). Kernel builds are counted in the client (once per kernel set, on the first run, if
the cache does not hold it yet; ``cold`` starts from an empty cache) and on the workers (0
when the modules are shipped).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from ..build import build_counts
from ..render.default_source import DEFAULT_SCENE
from ..sequence.frames import render_frame
from ..sequence.run import local_client, render_sequence
from ..sequence.shot import Shot

__all__ = ["bench_sequence", "bench_shot"]


def bench_shot(folder: Path, frames: int, width: int, wavelengths: int) -> Shot:
    """The benchmark's shot, writing into ``folder``."""
    render = {k: v for k, v in DEFAULT_SCENE.items() if k != "lens"}
    render.update(width=width, height=round(width * 9 / 16), wavelengths=wavelengths)
    keys = [{"frame": 1, "x": 6.0, "y": 3.0, "intensity": 1.0},
            {"frame": frames, "x": -6.0, "y": -2.0, "intensity": 0.6}]
    return Shot.from_dict({"lens": DEFAULT_SCENE["lens"], "frames": [1, frames],
                           "output": str(folder / "flare.####.exr"), "render": render,
                           "light": [{"keys": keys, "interpolation": "spline"}]},
                          source="bench shot")


def _loop(shot: Shot, threads: int | None) -> tuple[float, float]:
    """Wall and CPU seconds of rendering the shot's frames one after another here."""
    start, cpu = time.perf_counter(), time.process_time()
    for f in shot.frames():
        render_frame(replace(f, settings=replace(f.settings, threads=threads)), force=True)
    return time.perf_counter() - start, time.process_time() - cpu


def bench_sequence(frames: int = 24, repeats: int = 3, workers: int = 2, width: int = 640,
                   wavelengths: int = 12, cold: bool = False) -> dict:
    """Run the comparison (see the module docstring); returns the measured numbers.
    ``cold``: in a new, empty build cache (the first run then compiles the kernels too)."""
    if cold:
        with tempfile.TemporaryDirectory(prefix="flaregen-bench-cache-") as cache:
            previous = os.environ.get("FLAREGEN_CACHE")
            os.environ["FLAREGEN_CACHE"] = cache
            try:
                return bench_sequence(frames, repeats, workers, width, wavelengths)
            finally:
                if previous is None:
                    os.environ.pop("FLAREGEN_CACHE", None)
                else:
                    os.environ["FLAREGEN_CACHE"] = previous
    seq_all, seq_one, dask, in_frames, cpu = [], [], [], [], {"one": [], "dask": []}
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="flaregen-bench-") as tmp:
        shot = bench_shot(Path(tmp), frames, width, wavelengths)
        before = build_counts()
        t0 = time.perf_counter()
        with local_client(workers) as client:
            client.wait_for_workers(workers)
            startup = time.perf_counter() - t0
            first = None
            for _ in range(repeats):  # the shot first: its first run builds the kernels
                t = time.perf_counter()
                result = render_sequence(shot, client=client, force=True, progress=False)
                dask.append(time.perf_counter() - t)
                in_frames.append(sum(r.seconds for r in result.reports))
                cpu["dask"].append(sum(r.cpu_seconds for r in result.reports))
                first = first or result
                seq_all.append(_loop(shot, None)[0])
                wall, used = _loop(shot, 1)
                seq_one.append(wall)
                cpu["one"].append(used)
        after = build_counts()
    return {"frames": frames, "repeats": repeats, "workers": workers, "width": width,
            "wavelengths": wavelengths, "cluster_startup_seconds": startup,
            "sequential_seconds": statistics.median(seq_all),
            "sequential_one_thread_seconds": statistics.median(seq_one),
            "dask_seconds": statistics.median(dask),
            "speedup": statistics.median(seq_all) / statistics.median(dask),
            "dask_frame_seconds": statistics.median(in_frames),
            "cpu_seconds_one_thread_loop": statistics.median(cpu["one"]),
            "cpu_seconds_dask_frames": statistics.median(cpu["dask"]),
            "load_average": (load_before, os.getloadavg()[0]),
            "kernel_sets": first.kernel_sets,
            "client_builds_first_run": first.client_builds,
            "build_seconds_first_run": first.timings["build_seconds"],
            "client_builds_total": {k: after[k] - before[k] for k in after},
            "worker_builds_first_run": first.worker_builds,
            "all": {"sequential": seq_all, "sequential_one_thread": seq_one, "dask": dask}}
