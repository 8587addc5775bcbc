"""Piecewise and per-light fits: sub-pixel on the hard double Gauss paths, measured against
the exact tracer on held-out rays; the grid lookup against box containment; seams; the CLI."""

from __future__ import annotations

import importlib
import subprocess
import sys

import numpy as np
import pytest

from flaregen.errormap import error_stats, seam_steps_px, sensor_errors_px
from flaregen.fitdata import heldout, light_direction
from flaregen.passes.piecewise_fit import fit_piecewise
from flaregen.perlight import per_light_system
from flaregen.render.compare import compare_images
from flaregen.render.scene import PointLight

LIGHT = (6.0, 3.0)
HARD = [None, (2, 0), (9, 7), (10, 6), (10, 8)]
DEGREE = {None: 7, (2, 0): 7, (9, 7): 7, (10, 6): 7, (10, 8): 9}


@pytest.fixture(scope="session")
def per_light_fits(double_gauss):
    """Per-light piecewise fits of the hard paths (light at 6, 3 deg), one per path."""
    d = light_direction(double_gauss, LIGHT)
    return {path: fit_piecewise(double_gauss, path, 550.0, DEGREE[path], 0.1, direction=d)
            for path in HARD}


@pytest.mark.parametrize("path", HARD, ids=str)
def test_per_light_fits_are_sub_pixel_on_held_out_rays(double_gauss, per_light_fits, path):
    system, _ = per_light_fits[path]
    data = heldout(double_gauss, path, 550.0, LIGHT, count=50_000)
    stats = error_stats(sensor_errors_px(system, data, double_gauss))
    assert stats.rays == 50_000
    assert stats.max_px <= 0.1, stats
    # the directions are fixed: every piece has zero direction exponents
    assert all(not p.exponents[k][:, 2:].any() for p in system.pieces
               for k in range(len(p.outputs)))


def test_the_single_polynomial_of_a_hard_path_is_far_from_sub_pixel(double_gauss):
    """The same pupil at degree 7 as one polynomial: the pieces are what make it right."""
    d = light_direction(double_gauss, LIGHT)
    single, _ = fit_piecewise(double_gauss, (10, 8), 550.0, 7, 0.1, direction=d, max_pieces=1)
    data = heldout(double_gauss, (10, 8), 550.0, LIGHT, count=50_000)
    assert error_stats(sensor_errors_px(single, data, double_gauss)).max_px > 2.0


def test_piece_lookup_equals_box_containment(per_light_fits):
    system, _ = per_light_fits[(10, 8)]
    assert system.n_pieces > 1
    rng = np.random.default_rng(3)
    lo, hi = system.boxes[:, :, 0].min(axis=0), system.boxes[:, :, 1].max(axis=0)
    x = rng.uniform(lo[:2], hi[:2], size=(5000, 2))
    x = np.column_stack([x, np.broadcast_to(system.boxes[0, 2:, 0], (5000, 2))])
    inside = np.all((x[:, None, :2] >= system.boxes[None, :, :2, 0])
                    & (x[:, None, :2] < system.boxes[None, :, :2, 1]), axis=2)
    assert np.all(inside.sum(axis=1) == 1)  # the boxes tile the grid
    np.testing.assert_array_equal(system.piece_of(x), inside.argmax(axis=1))


def test_seams_are_below_twice_the_target(double_gauss, per_light_fits):
    """Pieces fitted on overlapping bands agree across their faces."""
    system, _ = per_light_fits[(10, 8)]
    data = heldout(double_gauss, (10, 8), 550.0, LIGHT, count=50_000)
    steps = seam_steps_px(system, data, double_gauss)
    assert len(steps) > 100
    assert steps.max() <= 0.2


def test_general_pieces_beat_one_polynomial_over_the_domain(double_gauss):
    """Positions and directions split: 8 pieces of degree 5 a third of one's held-out max
    (still far from sub-pixel: the per-light fits are what get there)."""
    data = heldout(double_gauss, (10, 6), 550.0)
    errors = []
    for pieces in (1, 8):
        system, _ = fit_piecewise(double_gauss, (10, 6), 550.0, 5, 0.1, max_pieces=pieces,
                                  validate=5000)
        assert system.n_pieces == pieces
        errors.append(error_stats(sensor_errors_px(system, data, double_gauss)).max_px)
    assert errors[1] < 0.5 * errors[0], errors


def test_per_light_render_matches_the_exact_render(double_gauss):
    driver = importlib.import_module("flaregen.render.driver")
    options = {"fstop": 4.0, "blades": 6, "width": 160, "height": 90, "wavelengths": 1,
               "method": "raster", "ghosts": ((2, 0), (10, 8))}
    light = PointLight(*LIGHT)
    exact = driver.render_scene(double_gauss, light, exact=True, **options).image
    per_light = driver.render_scene(double_gauss, light, per_light=True, **options)
    assert compare_images(per_light.image, exact).cosine >= 0.9995
    taylor = driver.render_scene(double_gauss, light, degree=3, **options).image
    assert compare_images(taylor, exact).cosine < compare_images(per_light.image, exact).cosine


def test_per_light_kernel_degree_follows_the_target(double_gauss):
    d = np.array([0.1, 0.05])
    _, loose = per_light_system(double_gauss, (10, 6), d, 550.0, 5, 1.0)
    _, tight = per_light_system(double_gauss, (10, 6), d, 550.0, 11, 1.0)
    assert tight < loose


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "flaregen", *args], capture_output=True,
                          text=True, timeout=300)


def test_accuracy_cli_per_light_rows():
    out = _cli("accuracy", "double-gauss", "--per-light", "6,3", "--ghosts", "10,6",
               "--degree", "7", "--quiet")
    assert out.returncode == 0, out.stderr
    row = [line for line in out.stdout.splitlines() if line.strip().startswith("(10, 6)")]
    assert len(row) == 1
    max_px = float(row[0].split()[-3])
    assert max_px <= 0.1


@pytest.mark.parametrize("args", [["--per-light", "6"], ["--per-light", "6,95"],
                                  ["--per-light", "6,3", "--target-px", "-1"],
                                  ["--piecewise", "--max-pieces", "0"]])
def test_accuracy_cli_bad_piecewise_options(args):
    out = _cli("accuracy", "double-gauss", *args)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()[-1]) < 300
