"""One frame, one task: skip it if done, else render it and write its EXR atomically.

:func:`render_frame` runs on a Dask worker (or anywhere): a frame whose file already holds
its settings hash is skipped (so a retried task whose first run got as far as writing does
not render again); otherwise it renders with the shipped module (or looks the module up in
the build cache), and writes the EXR through :func:`~flaregen.render.images.write_exr`
(written beside it, then renamed, by :meth:`RenderResult.save`) with the settings hash, the
frame number, the pixel scale and the frame's automatic exposure (of the stored pixels) in
the metadata. It returns a :class:`FrameReport`,
including how many kernel sets this frame had to derive or compile (0 when shipped).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..build import build_counts
from ..errors import FlaregenError, ImageError
from ..lens.adjust import kernel_lens
from ..lens.identity import optical_key
from ..render.driver import render_scene
from ..render.images import read_exr_header
from .shot import Frame

__all__ = ["FrameReport", "frame_done", "read_done", "render_frame"]

HASH_KEY = "flaregen_settings_hash"


@dataclass(frozen=True)
class FrameReport:
    """What happened to one frame: ``status`` rendered or skipped, the seconds it took,
    where (worker address, process id), the builds it needed, its automatic exposure and the
    CPU seconds of its process while it ran."""

    number: int
    status: str
    path: str
    seconds: float = 0.0
    worker: str = ""
    pid: int = 0
    builds: dict = field(default_factory=dict)
    exposure_ev: float | None = None
    cpu_seconds: float = 0.0
    lights: tuple = ()
    fstop: float | None = None
    focus: float | None = None


def read_done(path: Path, settings_hash: str) -> dict | None:
    """The EXR header of ``path`` if the file is a readable EXR written with
    ``settings_hash``, else None (missing, unreadable, other settings)."""
    try:
        header = read_exr_header(path)
    except (ImageError, OSError, RuntimeError):
        return None
    return header if header.get(HASH_KEY) == settings_hash else None


def frame_done(frame: Frame) -> bool:
    """Whether ``frame``'s file exists with its settings hash."""
    return read_done(frame.path, frame.settings_hash) is not None


def _where() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def _report(frame: Frame, status: str, seconds: float, builds: dict,
            exposure: float | None, cpu: float = 0.0) -> FrameReport:
    s = frame.settings
    return FrameReport(frame.number, status, str(frame.path), seconds, _where(), os.getpid(),
                       builds, exposure, cpu,
                       tuple((li.theta_x_deg, li.theta_y_deg, li.intensity)
                             for li in frame.lights), s.fstop, s.focus)


def render_frame(frame: Frame, module=None, local_directory: str | None = None,
                 force: bool = False) -> FrameReport:
    """Render and write ``frame`` (see the module docstring). ``module``: a
    :class:`~flaregen.sequence.ship.ModuleRef` of a module shipped into this worker's
    ``local_directory`` (None: the build cache's, building it if missing); ``force``:
    render even if the file is done."""
    start, cpu = time.perf_counter(), time.process_time()
    header = None if force else read_done(frame.path, frame.settings_hash)
    if header is not None:
        return _report(frame, "skipped", time.perf_counter() - start, {},
                       header.get("flaregen_exposure_ev"))
    before = build_counts()
    native = None
    if module is not None:
        from distributed import get_worker

        from .ship import load_shipped
        own = optical_key(kernel_lens(frame.lens, frame.settings.focus))
        if own != module.kernel_key or own != frame.kernel_key:
            raise FlaregenError(f"frame {frame.number}: the shipped module was built for "
                                "other optics than this frame's")
        native = load_shipped(module, local_directory or get_worker().local_directory)
    result = render_scene(frame.lens, list(frame.lights), frame.settings, module=native)
    s = frame.settings
    metadata = {"frame": frame.number, "settings_hash": frame.settings_hash,
                "fstop": s.fstop if s.fstop is not None else "lens",
                "focus_mm": "lens" if s.focus is None else
                ("inf" if math.isinf(s.focus) else s.focus)}
    frame.path.parent.mkdir(parents=True, exist_ok=True)
    ev = result.save(frame.path, png=False, half=frame.half, scale=frame.pixel_scale,
                     metadata=metadata).exposure_ev
    after = build_counts()
    builds = {k: after[k] - before[k] for k in after}
    return _report(frame, "rendered", time.perf_counter() - start, builds, ev,
                   time.process_time() - cpu)
