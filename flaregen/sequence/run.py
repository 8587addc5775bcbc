"""A shot on Dask: frames planned in the client, kernels built once, one task per frame.

Stages, in order: the shot's frames (:meth:`Shot.frames`); the frames still to do (a frame
whose EXR holds its settings hash is done); each kernel set the remaining frames need,
built once in the client (frames with equal optics share one: the light does not change the
kernels, focus and the f-stop do); a Dask client (a local cluster of ``workers`` processes
by default, or the scheduler at ``scheduler``); with ``modules="ship"`` the built modules
go to every worker in a :class:`~.ship.ModulePlugin` (workers build nothing), with
``modules="cache"`` workers look them up in the build cache (a cache shared with the
client: they find what the client built); one task per frame (:func:`~.frames.render_frame`);
progress for the whole shot as frames finish; the contact sheet. A worker that dies in the
middle of a frame loses only that task, which the scheduler runs again elsewhere
(``distributed.scheduler.allowed-failures`` times); frames that fail are reported, not lost.
"""

from __future__ import annotations

import contextlib
import logging
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..build import build_counts
from ..errors import FlaregenError, OptionError, ShotError
from ..extras import require_extra
from ..render.driver import prepare_render
from .contact import contact_sheet
from .frames import FrameReport, read_done, render_frame
from .shot import Frame, Shot, load_shot

__all__ = ["MODULE_MODES", "SequenceResult", "local_client", "render_sequence"]

MODULE_MODES = ("ship", "cache")


@dataclass(frozen=True)
class SequenceResult:
    """The frames' reports (by frame number), failures (frame -> message), wall time, the
    builds in the client and summed over the workers' frames, the kernel sets, and the
    contact sheet (None without a ``[contact]`` table or frames)."""

    reports: tuple[FrameReport, ...]
    failures: dict[int, str]
    wall_seconds: float
    client_builds: dict
    worker_builds: dict
    kernel_sets: int
    contact_sheet: Path | None = None
    timings: dict = field(default_factory=dict)

    @property
    def rendered(self) -> list[int]:
        return [r.number for r in self.reports if r.status == "rendered"]

    @property
    def skipped(self) -> list[int]:
        return [r.number for r in self.reports if r.status == "skipped"]

    def table(self) -> str:
        """The per-frame summary as aligned text."""
        rows = [("frame", "status", "lights (x, y deg, intensity)", "f-stop", "focus mm",
                 "seconds", "worker", "builds")]
        for r in self.reports:
            lights = "; ".join(f"{x:+.2f},{y:+.2f},{i:.3g}" for x, y, i in r.lights)
            rows.append((str(r.number), r.status, lights,
                         "lens" if r.fstop is None else f"{r.fstop:.3g}",
                         "lens" if r.focus is None else f"{r.focus:.5g}",
                         f"{r.seconds:.2f}", r.worker, str(sum(r.builds.values()))))
        for number, message in sorted(self.failures.items()):
            rows.append((str(number), "FAILED", message[:60], "", "", "", "", ""))
        widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
        return "\n".join("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True))
                         .rstrip() for row in rows)


class _Progress:
    """One line per finished frame: frames done of the shot, elapsed time and ETA."""

    def __init__(self, total: int, todo: int, enabled: bool, stream):
        self.total, self.todo, self.enabled = total, todo, enabled
        self.stream = stream or sys.stderr
        self.finished = 0
        self.start = time.perf_counter()
        self.already = total - todo

    def advance(self, text: str) -> None:
        self.finished += 1
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.finished * (self.todo - self.finished)
        self.stream.write(f"sequence: {self.already + self.finished}/{self.total} frames "
                          f"done, {elapsed:.1f} s elapsed, ETA {eta:.1f} s  ({text})\n")
        self.stream.flush()


def _kernel_sets(frames: list[Frame], source: str) -> dict[str, object]:
    """Each distinct kernel set of ``frames`` built (or found) once here: kernel key ->
    Module (from the first frame that needs it; exact frames need none)."""
    modules: dict[str, object] = {}
    for f in frames:
        if f.kernel_key in modules or f.settings.exact:
            continue
        try:
            modules[f.kernel_key] = prepare_render(f.lens, list(f.lights), f.settings).module
        except FlaregenError as exc:
            raise ShotError(f"{source}: frame {f.number}: {exc}") from None
    return modules


@contextlib.contextmanager
def _dask(client, scheduler: str | None, workers: int):
    """A Dask client: the one given, the scheduler's at ``scheduler``, or a local cluster
    of ``workers`` processes with one thread each (closed afterwards)."""
    if client is not None:
        yield client
        return
    if scheduler is not None:
        from distributed import Client

        try:
            c = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise OptionError(f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); "
                              "accepted: an address such as tcp://HOST:8786") from None
        try:
            yield c
        finally:
            c.close()
        return
    with local_client(workers) as c:
        yield c


@contextlib.contextmanager
def local_client(workers: int = 2):
    """A client of a local cluster of ``workers`` processes, one thread each, closed
    afterwards: no dashboard, no statistical profiler in the workers (it samples every
    task's stack every 10 ms), the scheduler on this machine only."""
    require_extra("farm", "a local Dask cluster")
    import dask
    from distributed import Client, LocalCluster

    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise OptionError(f"workers must be an integer in 1..256, got {workers!r}")
    options = {"n_workers": workers, "threads_per_worker": 1, "processes": True,
               "host": "127.0.0.1", "dashboard_address": None, "silence_logs": logging.ERROR,
               "scheduler_kwargs": {"dashboard": False, "dashboard_address": ":0"}}
    with dask.config.set({"distributed.worker.profile.enabled": False}), \
            LocalCluster(**options) as cluster, Client(cluster) as c:
        yield c


def _submit(c, frames: list[Frame], refs: dict, stream, progress: bool, total: int,
            force: bool):
    """Run one task per frame; returns (reports, failures)."""
    from distributed import as_completed

    futures = {c.submit(render_frame, f, refs.get(f.kernel_key), force=force,
                        key=f"flaregen-frame-{f.number}-{f.settings_hash[:12]}",
                        pure=False): f for f in frames}
    bar = _Progress(total, len(frames), progress, stream)
    reports, failures = [], {}
    for future in as_completed(futures):
        frame = futures[future]
        try:
            report = future.result()
        except Exception as exc:  # a frame's failure is reported, the others go on
            failures[frame.number] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            bar.advance(f"frame {frame.number} FAILED")
            continue
        reports.append(report)
        bar.advance(f"frame {report.number} {report.status} in {report.seconds:.2f} s on "
                    f"{report.worker}")
    return reports, failures


def render_sequence(shot, *, scheduler: str | None = None, client=None, workers: int = 2,
                    modules: str = "ship", force: bool = False, progress: bool = True,
                    stream=None, raise_on_failure: bool = True) -> SequenceResult:
    """Render a shot's frames on Dask (see the module docstring).

    Args:
        shot: a :class:`Shot`, a shot file path or a shot dictionary.
        scheduler: the address of a running Dask scheduler (default: a local cluster).
        client: a ``distributed.Client`` to use instead (not closed here).
        workers: worker processes of the local cluster (one thread each).
        modules: ``ship`` (send the built modules to the workers) or ``cache`` (workers
            use the build cache, which must be shared with the client).
        force: render every frame, even those already done with the same settings.
        progress: one line per finished frame on ``stream`` (default stderr).
        raise_on_failure: raise a FlaregenError naming the failed frames (else they are in
            ``failures``).
    """
    require_extra("farm", "rendering a shot on Dask")
    if modules not in MODULE_MODES:
        raise OptionError(f"modules must be one of {', '.join(MODULE_MODES)}, got {modules!r}")
    start = time.perf_counter()
    shot = load_shot(shot)
    frames = shot.frames()
    _check_outputs(shot, frames)
    reports, todo = [], []
    for f in frames:
        header = None if force else read_done(f.path, f.settings_hash)
        if header is None:
            todo.append(f)
        else:
            reports.append(FrameReport(f.number, "skipped", str(f.path), worker="(done)",
                                       exposure_ev=header.get("flaregen_exposure_ev"),
                                       lights=tuple((li.theta_x_deg, li.theta_y_deg,
                                                     li.intensity) for li in f.lights),
                                       fstop=f.settings.fstop, focus=f.settings.focus))
    before = build_counts()
    t_build = time.perf_counter()
    built = _kernel_sets(todo, shot.source) if todo else {}
    after = build_counts()
    client_builds = {k: after[k] - before[k] for k in after}
    t_dask = time.perf_counter()
    failures: dict[int, str] = {}
    t_frames = t_dask
    if todo:
        with _dask(client, scheduler, workers) as c:
            t_frames = time.perf_counter()
            refs, plugin = _ship(c, built) if modules == "ship" else ({}, None)
            try:
                done, failures = _submit(c, todo, refs, stream, progress, len(frames), force)
            finally:
                if plugin is not None:
                    with contextlib.suppress(Exception):
                        c.unregister_worker_plugin(plugin.name)
            reports.extend(done)
    t_end = time.perf_counter()
    reports.sort(key=lambda r: r.number)
    worker_builds = {k: sum(r.builds.get(k, 0) for r in reports) for k in client_builds}
    sheet = _contact(shot, reports)
    result = SequenceResult(tuple(reports), failures, time.perf_counter() - start,
                            client_builds, worker_builds, len(built), sheet,
                            {"build_seconds": t_dask - t_build,
                             "cluster_seconds": t_frames - t_dask,
                             "frames_seconds": t_end - t_frames})
    if failures and raise_on_failure:
        first = min(failures)
        raise FlaregenError(f"{len(failures)} of {len(frames)} frames failed; frame {first}: "
                            f"{failures[first]}")
    return result


def _ship(c, built: dict):
    """Register the plugin that carries the built modules to every worker."""
    from .ship import ModulePlugin, shipment

    cargo = [shipment(module, key) for key, module in built.items()]
    plugin = ModulePlugin(cargo)
    c.register_plugin(plugin, name=plugin.name)
    return {ref.kernel_key: ref for ref, _, _ in cargo}, plugin


def _writable_folder(folder: Path, what: str, shot: Shot) -> None:
    """Create ``folder`` if needed and write a scratch file in it; ShotError if it fails."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as exc:
        raise ShotError(f"{shot.source}: {what}: cannot write in {folder} "
                        f"({exc.strerror or exc})") from None


def _check_outputs(shot: Shot, frames: list[Frame]) -> None:
    """The frames' folders and the contact sheet can be written: checked before any work."""
    for folder in sorted({f.path.parent for f in frames}):
        _writable_folder(folder, "output", shot)
    if shot.contact is not None:
        path = shot.contact.path
        if path.is_dir() or (path.exists() and not os.access(path, os.W_OK)):
            raise ShotError(f"{shot.source}: [contact] path: cannot write {path} (a folder "
                            "or read-only)")
        _writable_folder(path.parent, "[contact] path", shot)


def _contact(shot: Shot, reports: list[FrameReport]) -> Path | None:
    spec = shot.contact
    if spec is None or not reports:
        return None
    chosen = [(r.number, Path(r.path)) for r in reports
              if (r.number - shot.first) % spec.every == 0]
    if not chosen:
        return None
    exposure = shot.exposure
    if exposure is None:
        evs = [r.exposure_ev for r in reports if isinstance(r.exposure_ev, int | float)]
        exposure = statistics.median(evs) if evs else 0.0
    return contact_sheet(chosen, spec.path, exposure, spec.columns,
                         spec.tile_width)
