"""Frames benchmark: a moving light rendered frame after frame in one session.

Takes a frame count and size (default: 24 frames at 960 x 540 of the default scene, every
ghost, 12 wavelengths); renders the light along an ellipse through the field
(:func:`light_path`) in one :class:`~flaregen.render.session.Session`, after one warm-up
frame (the session's setup: kernels looked up, tables built), and reports the median time
per frame with its split: Python (everything outside the native call), the native call's
wall time, and the native thread-seconds per part (pre-pass, kernels, quadtree, triangles
with their pixels, accumulation), the process's CPU time per frame (less sensitive to other
work on the machine than wall time) and how evenly the threads were loaded. Checks one
frame against :func:`flaregen.render_scene` of the same settings (cosine, energy ratio) and
records the machine's load average, since other work on a shared machine shows in every
time.
"""

from __future__ import annotations

import math
import os
import resource
import statistics
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..render import PointLight, Session, compare_images, render_scene
from ..render.default_source import DEFAULT_SCENE

__all__ = ["FramesBench", "light_path", "run_frames_bench"]

NATIVE_PARTS = ("prepass_seconds", "kernel_seconds", "tree_seconds", "raster_seconds",
                "accumulate_seconds")


def light_path(frames: int, reach_deg: tuple[float, float] = (5.0, 2.5)) -> list:
    """``frames`` point lights on an ellipse of half-axes ``reach_deg`` (field angles)."""
    return [PointLight(reach_deg[0] * math.cos(2 * math.pi * i / frames),
                       reach_deg[1] * math.sin(2 * math.pi * i / frames), 1.0)
            for i in range(frames)]


@dataclass(frozen=True)
class FramesBench:
    width: int
    height: int
    frames: int
    paths: int
    wavelengths: int
    threads: int
    ms_per_frame: float          # median wall time per frame
    python_ms: float             # median Python time per frame (outside the native call)
    native_ms: float             # median wall time of the native call
    native_thread_ms: dict       # median thread-milliseconds per native part
    cpu_ms: float                # median process CPU time (user + system) per frame
    balance: float               # median busiest thread's work over the mean thread's
    first_frame_ms: float        # the warm-up frame (setup included)
    triangles: int               # of the median frame
    pixels: int                  # covered pixel-wavelengths of the median frame
    check_cosine: float          # one frame against render_scene of the same settings
    check_energy_ratio: float
    load_average: tuple[float, float]  # 1-minute load before and after
    per_frame_ms: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def run_frames_bench(frames: int = 24, width: int = 960, threads: int | None = None,
                     check: bool = True, progress=None) -> FramesBench:
    """Render ``frames`` frames of a moving light (see the module docstring)."""
    say = progress or (lambda text: None)
    height = round(width * 9 / 16)
    options = {"width": width, "height": height, "threads": threads}
    load_before = os.getloadavg()[0]
    session = Session(**options)
    lights = light_path(frames)
    t0 = time.perf_counter()
    session.render(lights[0])
    first = time.perf_counter() - t0
    stats, cpu = [], []
    for i, light in enumerate(lights):
        say(f"frame {i + 1}/{frames}")
        c0 = _cpu_seconds()
        result = session.render(light)
        cpu.append(_cpu_seconds() - c0)
        stats.append(result.stats)
    load_after = os.getloadavg()[0]
    walls = [s["wall_seconds"] for s in stats]
    median = statistics.median(walls)
    mid = stats[min(range(frames), key=lambda i: abs(walls[i] - median))]
    cosine = energy = float("nan")
    if check:
        say("check against render_scene")
        scene = {k: v for k, v in DEFAULT_SCENE.items() if k != "lens"}
        reference = render_scene(DEFAULT_SCENE["lens"], lights[-1], **scene, **options).image
        image = result.image
        cosine = compare_images(image, reference).cosine
        energy = float(np.sum(image, dtype=np.float64) / np.sum(reference, dtype=np.float64))
    ms = 1e3
    return FramesBench(
        width=width, height=height, frames=frames,
        paths=len(result.metadata["paths"].split(";")),
        wavelengths=session.settings.wavelengths, threads=int(mid["threads"]),
        ms_per_frame=ms * median,
        python_ms=ms * statistics.median(s["python_seconds"] for s in stats),
        native_ms=ms * statistics.median(s["native_seconds"] for s in stats),
        native_thread_ms={k: ms * statistics.median(s.get(k, 0.0) for s in stats)
                          for k in NATIVE_PARTS},
        cpu_ms=ms * statistics.median(cpu),
        balance=statistics.median(_balance(s) for s in stats),
        first_frame_ms=ms * first, triangles=int(mid["triangles"]), pixels=int(mid["pixels"]),
        check_cosine=cosine, check_energy_ratio=energy,
        load_average=(load_before, load_after), per_frame_ms=[ms * w for w in walls])


def _cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _balance(stats: dict) -> float:
    """The busiest thread's work over the mean thread's (1: evenly loaded)."""
    busy, threads = stats.get("busy_seconds", 0.0), int(stats["threads"])
    return stats["busiest_thread_seconds"] * threads / busy if busy > 0 else 1.0
