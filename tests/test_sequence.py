"""Shots on Dask: a local cluster of 2 worker processes (started once), frames compared with
sequential `flaregen render` runs, a worker killed mid-frame, re-runs, shipped kernels."""

from __future__ import annotations

import itertools
import math
import os
import signal
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from distributed.diagnostics.plugin import WorkerPlugin

from flaregen.cli import main
from flaregen.errors import ShotError
from flaregen.render.images import read_exr, read_exr_header, write_exr
from flaregen.sequence import Shot, Track, load_shot, render_sequence
from flaregen.sequence.run import local_client

RENDER = {"width": 160, "height": 90, "degree": 3, "wavelengths": 3}
START, END = (3.0, 1.5, 1.0), (-2.0, -1.0, 0.5)  # light (x deg, y deg, intensity)


def _shot(out: Path, **extra) -> dict:
    light = [{"frame": 0, "x": START[0], "y": START[1], "intensity": START[2]},
             {"frame": 3, "x": END[0], "y": END[1], "intensity": END[2]}]
    return {"lens": "doublet", "frames": [0, 3], "output": str(out / "flare.####.exr"),
            "render": dict(RENDER), "light": [{"keys": light}], **extra}


def _light_at(k: int) -> tuple[float, float, float]:
    """The linear keyframe interpolation, computed here by hand."""
    return tuple(a + (b - a) * k / 3 for a, b in zip(START, END, strict=True))


def _power(path: Path) -> np.ndarray:
    """An EXR's pixels divided by its recorded pixel scale (the deposited power)."""
    return read_exr(path) / np.float32(read_exr_header(path)["flaregen_pixel_scale"])


def _assert_same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape and a.max() > 0
    assert np.allclose(a, b, rtol=1e-5, atol=1e-6 * float(b.max()))


@pytest.fixture(scope="session")
def dask_client():
    with local_client(2) as client:
        client.wait_for_workers(2)
        yield client


@pytest.fixture(scope="session")
def sequential(tmp_path_factory) -> list[np.ndarray]:
    """The 4 frames as 4 sequential `flaregen render` runs with the same settings."""
    folder = tmp_path_factory.mktemp("sequential")
    images = []
    for k in range(4):
        x, y, i = _light_at(k)
        out = folder / f"frame{k}.exr"
        assert main(["render", "--lens", "doublet", "--light", f"{x!r},{y!r},{i!r}",
                     "--width", "160", "--height", "90", "--degree", "3", "--wavelengths", "3",
                     "--threads", "1", "--out", str(out), "--quiet"]) == 0
        images.append(_power(out))
    return images


def test_four_frame_shot_equals_four_sequential_renders(dask_client, sequential, tmp_path,
                                                        capsys):
    result = render_sequence(_shot(tmp_path), client=dask_client, progress=False)
    assert result.rendered == [0, 1, 2, 3] and not result.failures
    for k in range(4):
        path = tmp_path / f"flare.{k:04d}.exr"
        _assert_same(_power(path), sequential[k])
        assert read_exr_header(path)["flaregen_frame"] == k
    assert not np.allclose(sequential[0], sequential[3])  # the light really moves
    assert result.worker_builds == {"derived": 0, "compiled": 0}
    assert len({r.worker for r in result.reports}) == 2  # both workers took frames


class _KillOnce(WorkerPlugin):
    """A worker plugin: the first worker to start executing frame 2 kills itself with
    SIGKILL as the frame starts, so that it dies holding the frame however fast frames have
    become (a timer 20 ms later let a 120 px frame finish first), once: a marker file holds
    its pid."""

    name = "test-kill-once"

    def __init__(self, marker: str):
        self.marker = marker

    def setup(self, worker) -> None:
        pass

    def transition(self, key, start, finish, **kwargs) -> None:
        if finish != "executing" or not str(key).startswith("flaregen-frame-2-"):
            return
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)


def test_killed_worker_mid_frame_still_gives_the_complete_sequence(dask_client, sequential,
                                                                  tmp_path):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    marker = tmp_path / "killed.pid"
    dask_client.register_plugin(_KillOnce(str(marker)), name=_KillOnce.name)
    try:
        result = render_sequence(_shot(tmp_path / "out"), client=dask_client, progress=False)
    finally:
        dask_client.unregister_worker_plugin(_KillOnce.name)
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    killed = int(marker.read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(killed, 0)  # that worker process is gone
    # every frame is there and right, whichever way the scheduler got there: the killed
    # worker may have held a finished frame that was found done and skipped on the retry
    assert sorted(result.rendered + result.skipped) == [0, 1, 2, 3] and not result.failures
    assert 2 in result.rendered
    assert next(r for r in result.reports if r.number == 2).pid != killed  # retried elsewhere
    for k in range(4):
        _assert_same(_power(tmp_path / "out" / f"flare.{k:04d}.exr"), sequential[k])
    dask_client.wait_for_workers(2, timeout=60)  # the nanny restarted it


def test_rerun_renders_only_missing_or_stale_frames(dask_client, sequential, tmp_path):
    shot = _shot(tmp_path)
    render_sequence(shot, client=dask_client, progress=False)
    frame = {k: tmp_path / f"flare.{k:04d}.exr" for k in range(4)}
    kept = {k: frame[k].stat().st_mtime_ns for k in (0, 3)}
    frame[1].unlink()  # never written (the run was interrupted)
    write_exr(frame[2], sequential[2], {"settings_hash": "other settings"})  # stale
    (tmp_path / ".flare.0001.exr.4242.tmp").write_bytes(b"left by a killed writer")
    again = render_sequence(shot, client=dask_client, progress=False)
    assert again.rendered == [1, 2] and again.skipped == [0, 3]
    assert all(frame[k].stat().st_mtime_ns == kept[k] for k in (0, 3))
    for k in range(4):
        _assert_same(_power(frame[k]), sequential[k])
    brighter = _shot(tmp_path)
    brighter["light"][0]["keys"][0]["intensity"] = 2.0  # frames 0..2 change, 3 does not
    assert render_sequence(brighter, client=dask_client, progress=False).rendered == [0, 1, 2]


def test_an_animated_fstop_shares_one_kernel_set(tmp_path):
    """Stopping down changes only the stop: every frame of an f-stop track has the kernel
    key of the lens at its full aperture (one kernel set for the whole shot)."""
    shot = load_shot({**_shot(tmp_path, lens="double-gauss"),
                      "fstop": {"interpolation": "step",
                                "keys": [{"frame": 0, "value": 8.0}, {"frame": 2, "value": 16.0}]}})
    frames = [shot.frame(k) for k in range(4)]
    assert {f.settings.fstop for f in frames} == {8.0, 16.0}
    assert len({f.kernel_key for f in frames}) == 1


def test_focus_keyframes_build_each_kernel_set_once_and_ship_it(dask_client, tmp_path):
    shot = _shot(tmp_path, focus={"interpolation": "step",
                                  "keys": [{"frame": 0, "value": 4321.0},
                                           {"frame": 2, "value": 8765.0}]},
                 contact={"every": 2, "columns": 2, "tile_width": 80})
    result = render_sequence(shot, client=dask_client, progress=False)
    assert result.kernel_sets == 2
    assert result.client_builds["derived"] == 2  # one per focus, not one per frame
    assert result.worker_builds == {"derived": 0, "compiled": 0}
    x, y, i = _light_at(3)
    alone = tmp_path / "alone.exr"
    assert main(["render", "--lens", "doublet", "--light", f"{x!r},{y!r},{i!r}", "--focus",
                 "8765", "--width", "160", "--height", "90", "--degree", "3", "--wavelengths",
                 "3", "--threads", "1", "--out", str(alone), "--quiet"]) == 0
    _assert_same(_power(tmp_path / "flare.0003.exr"), _power(alone))
    assert read_exr_header(tmp_path / "flare.0003.exr")["flaregen_focus_mm"] == 8765.0
    png = result.contact_sheet.read_bytes()  # frames 0 and 2, side by side, 80 x 45 tiles
    assert png[12:16] == b"IHDR" and struct.unpack(">II", png[16:24]) == (2 * 80 + 12, 45 + 8)
    shared = render_sequence(shot, client=dask_client, progress=False, force=True,
                             modules="cache")  # workers find the client's build in the cache
    assert shared.rendered == [0, 1, 2, 3] and shared.client_builds["derived"] == 0
    assert shared.worker_builds == {"derived": 0, "compiled": 0}


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


GOOD = """lens = "doublet"
frames = [1, 4]
output = "f.####.exr"
[[light]]
keys = [{ frame = 1, x = 1.0, y = 0.5 }, { frame = 4, x = 2.0, y = 1.0 }]
"""


def test_exact_shot_builds_and_ships_no_kernels(dask_client, tmp_path):
    """Exact frames run the exact tracer inside the prebuilt core: no kernel set anywhere."""
    render = {"width": 48, "height": 27, "wavelengths": 1, "exact": True, "samples": 3000,
              "ghosts_only": True, "method": "splat"}
    result = render_sequence(_shot(tmp_path, render=render), client=dask_client,
                             progress=False)
    assert result.kernel_sets == 0
    assert result.client_builds == {"derived": 0, "compiled": 0}
    assert result.worker_builds == {"derived": 0, "compiled": 0}
    for k in (0, 3):
        assert _power(tmp_path / f"flare.{k:04d}.exr").max() > 0


@pytest.mark.parametrize(("edit", "fragment"), [
    (lambda t: t.replace('output = "f.####.exr"\n', ""), "missing key 'output'"),
    (lambda t: t.replace("[1, 4]", "[4, 1]"), "frames: the range [4, 1] is reversed"),
    (lambda t: t.replace('"doublet"', '"no-such-lens"'), "lens 'no-such-lens'"),
    (lambda t: t.replace("frame = 4", "frame = 1"), "keys[1] frame: 1 does not come after"),
    (lambda t: "colour_grade = 2\n" + t, "unknown key 'colour_grade'; accepted: lens"),
    (lambda t: t.replace("x = 2.0", "x = 2.0, z = 1"), "unknown key 'z'; accepted: frame"),
    (lambda t: t.replace("[[light]]", '[[light]]\ninterpolation = "cubic"'),
     "interpolation: 'cubic' is not one of linear, spline, step"),
    (lambda t: t.replace("f.####.exr", "f.exr"), "output: 'f.exr' needs exactly one run"),
    (lambda t: t + "[render]\nwavelengths = 0\n", "[render]: wavelengths must be"),
    (lambda t: t + "[fstop]\nkeys = [{ frame = 1, value = 0.9 }]\n", "frame 1: f/0.9 is faster"),
    (lambda t: t.replace("frames = [1, 4]\n", ""), "missing key 'frames'"),
    (lambda t: "half = true\n" + t, "half: half floats lose values below 6e-8"),
    (lambda t: t.replace("x = 2.0", "x = 2.0, intensity = 0"), "intensity: must be a number > 0"),
    (lambda t: t.replace("x = 2.0", "x = 40.0"), "frame 2: the light at 14.01 deg lies outside"),
    (lambda t: t + "[render]\nper_light = true\n", "[render] per_light: kernels fitted to each"),
    (lambda t: t + "[render]\npiecewise = true\n", "[render] piecewise: kernels fitted to each"),
    (lambda t: "deep = " + "[" * 5000 + "]" * 5000 + "\n" + t, "nested too deeply"),
    (lambda t: t + '[contact]\npath = "shot.toml/sheet.png"\n',
     "[contact] path: cannot write in"),
])
def test_bad_shot_files_give_one_line_errors(tmp_path, capsys, edit, fragment):
    shot = _write(tmp_path / "shot.toml", edit(GOOD))
    assert main(["sequence", str(shot)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"flaregen: error: {shot}: ") and "\n" not in err, err
    assert fragment in err, err
    assert not list(tmp_path.glob("f.*.exr"))  # refused before any frame was rendered


def test_a_contact_sheet_that_is_a_folder_is_refused_before_any_frame(tmp_path):
    (tmp_path / "sheet.png").mkdir()
    shot = _write(tmp_path / "shot.toml", GOOD + '[contact]\npath = "sheet.png"\n')
    with pytest.raises(ShotError, match=r"cannot write .*sheet\.png"):
        render_sequence(shot, progress=False)
    assert not list(tmp_path.glob("f.*.exr"))


def test_a_shot_file_with_a_byte_order_mark_loads(tmp_path):
    shot = _write(tmp_path / "shot.toml", "\ufeff" + GOOD)
    assert [f.number for f in Shot.load(shot).frames()] == [1, 2, 3, 4]


def test_good_shot_interpolates_lights_and_hashes_settings(tmp_path):
    shot = Shot.load(_write(tmp_path / "shot.toml", GOOD))
    frames = shot.frames()
    assert [f.number for f in frames] == [1, 2, 3, 4]
    assert frames[1].lights[0].theta_x_deg == pytest.approx(1.0 + 1.0 / 3)
    assert frames[1].path == tmp_path / "f.0002.exr"
    assert frames[0].settings.threads == 1
    assert len({f.settings_hash for f in frames}) == 4  # the light differs frame to frame
    assert len({f.kernel_key for f in frames}) == 1     # one kernel set: the optics do not
    with pytest.raises(ShotError, match="light"):
        Shot.from_dict({"lens": "doublet", "frames": [0, 1], "output": "a.#.exr"})


def test_tracks_linear_step_and_monotone_spline():
    linear = Track((0, 10), ((0.0, 5.0), (10.0, 0.0)))
    assert linear.at(-3) == (0.0, 5.0) and linear.at(4) == (4.0, 3.0) and linear.at(20) == (
        10.0, 0.0)
    step = Track((0, 5, 9), ((1.0,), (2.0,), (3.0,)), "step")
    assert [step.at(f)[0] for f in (0, 4, 5, 8, 9)] == [1.0, 1.0, 2.0, 2.0, 3.0]
    # by hand: keys (0, 0), (1, 1), (2, 0): Fritsch-Carlson slopes 2, 0, -2, so at 0.5 the
    # cubic Hermite is 0.125 * 2 + 0.5 * 1 = 0.75
    peak = Track((0, 1, 2), ((0.0,), (1.0,), (0.0,)), "spline")
    assert peak.at(0.5)[0] == pytest.approx(0.75) and peak.at(1)[0] == 1.0
    # monotone keys: no overshoot, the interpolant stays monotone
    rise = Track((0, 1, 2, 6), ((0.0,), (0.1,), (0.9,), (1.0,)), "spline")
    values = [rise.at(t / 10)[0] for t in range(61)]
    assert all(b >= a for a, b in itertools.pairwise(values))
    assert min(values) == 0.0 and max(values) == 1.0
    assert math.isclose(rise.at(2)[0], 0.9)


def test_cli_sequence_on_a_running_scheduler(dask_client, tmp_path, capsys):
    text = GOOD.replace("frames = [1, 4]", "frames = [1, 2]") + (
        "[render]\nwidth = 160\nheight = 90\nwavelengths = 3\n[contact]\nevery = 1\n")
    shot = _write(tmp_path / "shot.toml", text)
    argv = ["sequence", str(shot), "--scheduler", dask_client.scheduler.address]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "sequence: 2/2 frames done" in captured.err and "ETA" in captured.err
    assert captured.out.startswith("frame  status") and "2 frames rendered, 0 skipped" in (
        captured.out)
    assert (tmp_path / "f.0001.exr").is_file() and (tmp_path / "contact.png").is_file()
    assert main([*argv, "--quiet"]) == 0
    assert "0 frames rendered, 2 skipped" in capsys.readouterr().out
