"""Render sessions: a frame equals render_scene of the same lens, light and settings; a
moving light and changed settings reuse the kernels; bad input is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flaregen.bench.frames import light_path
from flaregen.cli import main
from flaregen.errors import OptionError
from flaregen.render import PointLight, Session, compare_images, render_scene

SCENE = {"width": 160, "height": 90, "wavelengths": 3, "select": "top:4", "blades": 6,
         "fstop": 8.0, "starburst": 1e-3}


@pytest.fixture(scope="module")
def session(double_gauss):
    return Session(double_gauss, **SCENE)


def _same(a: np.ndarray, b: np.ndarray) -> None:
    assert compare_images(a, b).cosine >= 0.99999
    assert abs(float(a.sum(dtype=np.float64) / b.sum(dtype=np.float64)) - 1.0) < 1e-4


@pytest.mark.parametrize("changes", [{}, {"fstop": 5.6}, {"blades": 0},
                                     {"coating": "none"}])
def test_a_frame_is_the_render_of_the_same_settings(session, double_gauss, changes):
    light = PointLight(3.0, -1.5)
    frame = session.render(light, **changes)
    reference = render_scene(double_gauss, light, **{**SCENE, **changes})
    _same(frame.image, reference.image)
    _same(frame.ghost_image, reference.ghost_image)
    assert frame.stats["python_seconds"] >= 0 and frame.stats["native_seconds"] > 0


def test_a_moving_light_moves_the_ghosts_and_keeps_the_kernels(session):
    first = session.render(PointLight(4.0, 2.0), starburst=0.0)
    module = next(iter(session._setups.values())).module
    second = session.render(PointLight(-4.0, 2.0), starburst=0.0)
    stopped = session.render(PointLight(-4.0, 2.0), starburst=0.0, fstop=11.0)
    # the lens and the six-blade iris are mirror symmetric: the light mirrored across the
    # vertical axis mirrors the whole flare (and the ghosts do move)
    mirrored = compare_images(first.ghost_image[:, ::-1], second.ghost_image).cosine
    assert mirrored > 0.99999
    assert compare_images(first.ghost_image, second.ghost_image).cosine < 0.95
    assert all(s.module is module for s in session._setups.values())
    # the light's own image through a stop-limited lens: f/8 -> f/11 lets (8/11)^2 through
    ratio = ((stopped.image - stopped.ghost_image).sum()
             / (second.image - second.ghost_image).sum())
    assert ratio == pytest.approx((8 / 11) ** 2, rel=2e-3)


def test_session_refuses_what_it_cannot_render(session, double_gauss):
    with pytest.raises(OptionError, match="point lights"):
        session.render("not a light")
    with pytest.raises(OptionError, match="outside the lens's field"):
        session.render(PointLight(40.0, 0.0))
    with pytest.raises(OptionError, match="faster than"):
        session.render(fstop=1.0)
    with pytest.raises(OptionError, match="per-light"):
        Session(double_gauss, per_light=True)


def test_light_path_stays_inside_the_default_field():
    lights = light_path(24)
    assert len(lights) == 24 and len({(s.theta_x_deg, s.theta_y_deg) for s in lights}) == 24
    assert max(np.hypot(s.theta_x_deg, s.theta_y_deg) for s in lights) <= 5.0 + 1e-12


@pytest.mark.slow
def test_bench_frames_writes_its_split(tmp_path, capsys):
    out = tmp_path / "frames.json"
    assert main(["bench", "--frames", "3", "--width", "160", "--json", str(out),
                 "--quiet"]) == 0
    report = json.loads(out.read_text())
    assert report["frames"] == 3 and report["width"] == 160 and report["paths"] == 46
    assert report["wavelengths"] == 12 and len(report["per_frame_ms"]) == 3
    assert report["check_cosine"] >= 0.99999
    assert abs(report["check_energy_ratio"] - 1.0) < 1e-4
    assert set(report["native_thread_ms"]) == {"prepass_seconds", "kernel_seconds",
                                               "tree_seconds", "raster_seconds",
                                               "accumulate_seconds"}
    assert report["cpu_ms"] > 0 and 1.0 <= report["balance"] <= report["threads"]
    assert "ms per frame" in capsys.readouterr().out


def test_bench_frames_refuses_a_bad_count(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--frames", "0"])
    assert "frame count" in capsys.readouterr().err
