"""Piecewise and per-light fits: sub-pixel on the hard double Gauss paths, measured against
the exact tracer on held-out rays; the grid lookup against box containment; seams; the CLI."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from flaregen.build import build
from flaregen.cli import main
from flaregen.codegen import generate
from flaregen.codegen.emit import PIECE_CHUNK
from flaregen.domain import on_sensor
from flaregen.errors import OptionError
from flaregen.fitting.errormap import error_stats, seam_steps_px, sensor_errors_px
from flaregen.fitting.fitdata import heldout, light_direction
from flaregen.fitting.perlight import per_light_kernels, per_light_system
from flaregen.fitting.piecewise import fit_piecewise, refit_partition
from flaregen.poly.piecewise import PiecewiseSystem
from flaregen.render.compare import compare_images
from flaregen.render.scene import PointLight
from flaregen.trace import trace

LIGHT = (6.0, 3.0)
HARD = [None, (2, 0), (9, 7), (10, 6), (10, 8)]
DEGREE = {None: 7, (2, 0): 7, (9, 7): 7, (10, 6): 7, (10, 8): 9}


@pytest.fixture(scope="session")
def per_light_fits(double_gauss):
    """Per-light piecewise fits of the hard paths (light at 6, 3 deg), one per path."""
    d = light_direction(double_gauss, LIGHT)
    return {path: fit_piecewise(double_gauss, path, 550.0, DEGREE[path], 0.1, direction=d)
            for path in HARD}


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_seams_are_below_twice_the_target(double_gauss, per_light_fits):
    """Pieces fitted on overlapping bands agree across their faces."""
    system, _ = per_light_fits[(10, 8)]
    data = heldout(double_gauss, (10, 8), 550.0, LIGHT, count=50_000)
    steps = seam_steps_px(system, data, double_gauss)
    assert len(steps) > 100
    assert steps.max() <= 0.2


@pytest.mark.slow
def test_general_pieces_beat_one_polynomial_over_the_domain(double_gauss):
    """Positions and directions split: 6 pieces of degree 3 cut the held-out p99.9 (the
    max stays far from sub-pixel: the per-light fits are what get there)."""
    data = heldout(double_gauss, (10, 6), 550.0)
    errors = []
    for pieces in (1, 6):
        system, _ = fit_piecewise(double_gauss, (10, 6), 550.0, 3, 0.1, max_pieces=pieces,
                                  validate=5000)
        assert system.n_pieces == pieces
        errors.append(error_stats(sensor_errors_px(system, data, double_gauss)))
    assert errors[1].p999_px < 0.85 * errors[0].p999_px, errors
    assert errors[1].max_px > 10.0


@pytest.mark.slow
def test_general_fit_splits_past_the_field_edge_shell(double_gauss):
    """(9, 7) over positions and directions, 16 pieces of degree 5: the error sits on the
    field's edge, next to a pole of the landing map; splitting where no midpoint split
    helps, with Lawson rounds, cuts the held-out p99.9 (exact tracer) to under 0.6 of the
    plain midpoint rule's (found: 28.4 -> 15.3 px, max 71 -> 54 px) and splits directions."""
    data = heldout(double_gauss, (9, 7), 550.0)
    old, _ = fit_piecewise(double_gauss, (9, 7), 550.0, 5, 0.1, max_pieces=16, lawson=0,
                           force_split=False, shared_rays=False)
    new, log = fit_piecewise(double_gauss, (9, 7), 550.0, 5, 0.1, max_pieces=16)
    before = error_stats(sensor_errors_px(old, data, double_gauss))
    after = error_stats(sensor_errors_px(new, data, double_gauss))
    assert new.n_pieces == 16 and {"dx", "dy"} <= set(new.split_inputs), log.splits
    assert after.p999_px < 0.6 * before.p999_px and after.max_px < before.max_px, after


@pytest.mark.slow
def test_compiled_piecewise_kernel_matches_the_pieces(double_gauss, per_light_fits):
    """One piecewise unit (grid lookup, runs of one piece) against the NumPy evaluation of
    each ray's piece, on rays in random and in piece order, float64; the Python reference is
    independent of the C++ lookup."""
    system, _ = per_light_fits[(10, 8)]
    module = build(generate({"pw": system, "one": system.pieces[0]}, dtype="float64"))
    assert len(module.kernels) == 2
    data = heldout(double_gauss, (10, 8), 550.0, LIGHT, count=50_000)
    x = np.ascontiguousarray(data.inputs[:3000, :4])
    order = np.argsort(system.piece_of(x), kind="stable")
    for rays in (x, np.ascontiguousarray(x[order])):
        expected = np.array([system.pieces[p].evaluate(r) for p, r in
                             zip(system.piece_of(rays), rays, strict=True)])
        np.testing.assert_allclose(module.evaluate("pw", rays), expected, rtol=0, atol=1e-9)


@pytest.mark.slow
def test_compiled_piecewise_kernel_in_random_order_over_several_chunks(per_light_fits):
    """Rays in random order over the whole grid (every piece, several chunks of the unit's
    counting sort, a tail that fills no block): the compiled unit against each ray's piece
    found by box containment and evaluated in NumPy, float64; batch and scalar entry points,
    and batches shorter than a block."""
    system, _ = per_light_fits[(10, 8)]
    module = build(generate({"pw": system}, dtype="float64"))
    rng = np.random.default_rng(11)
    n = 3 * PIECE_CHUNK + 37
    lo, hi = system.boxes[:, :2, 0].min(axis=0), system.boxes[:, :2, 1].max(axis=0)
    x = np.column_stack([rng.uniform(lo, hi, size=(n, 2)),
                         np.broadcast_to(system.boxes[0, 2:, 0], (n, 2))])
    inside = np.all((x[:, None, :2] >= system.boxes[None, :, :2, 0])
                    & (x[:, None, :2] < system.boxes[None, :, :2, 1]), axis=2)
    assert np.all(inside.sum(axis=1) == 1)
    which = inside.argmax(axis=1)
    assert set(which.tolist()) == set(range(system.n_pieces))
    expected = np.empty((n, system.n_outputs))
    for p, piece in enumerate(system.pieces):
        expected[which == p] = piece.evaluate(x[which == p])
    np.testing.assert_allclose(module.evaluate("pw", x), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(module.evaluate_scalar("pw", x[:500]), expected[:500], rtol=0,
                               atol=1e-9)
    for m in (1, 3, 5):
        np.testing.assert_allclose(module.evaluate("pw", x[:m]), expected[:m], rtol=0,
                                   atol=1e-9)


@pytest.fixture(scope="session")
def seam_renders(double_gauss):
    driver = importlib.import_module("flaregen.render.driver")
    options = {"blades": 6, "width": 240, "height": 135, "wavelengths": 1,
               "method": "raster", "ghosts": ((10, 8),), "ghosts_only": True}
    light = PointLight(*LIGHT)
    exact = driver.render_scene(double_gauss, light, exact=True, **options).image
    prepared = driver.prepare_render(double_gauss, light, per_light=True, **options)
    per_light = driver.render_scene(double_gauss, light, per_light=True, **options).image
    taylor = driver.render_scene(double_gauss, light, degree=5, **options).image
    return exact, per_light, taylor, prepared


@pytest.mark.slow
def test_per_light_render_matches_the_exact_render(seam_renders):
    exact, per_light, taylor, _ = seam_renders
    assert compare_images(per_light, exact).cosine >= 0.9995
    assert compare_images(taylor, exact).cosine < compare_images(per_light, exact).cosine
    np.testing.assert_allclose(per_light.sum(), exact.sum(), rtol=2e-3)


@pytest.mark.slow
def test_no_seam_along_piece_boundaries(double_gauss, seam_renders):
    """Pixels where the pieces' faces land (exact trace of points on the faces) differ from
    the exact render no more than the other lit pixels do."""
    exact, per_light, _, prepared = seam_renders
    direction = prepared.emitters.directions[0]
    system = per_light_kernels(double_gauss, direction, [(10, 8)], [550.0])["g10_8_w00"]
    assert isinstance(system, PiecewiseSystem) and system.n_pieces > 1
    lo, hi = np.asarray(system.lo), np.asarray(system.hi)
    faces = []
    for v in (0, 1):
        for k in range(1, system.cells[v]):
            t = np.linspace(lo[1 - v], hi[1 - v], 2000)
            pts = np.zeros((2000, 4))
            pts[:, v] = lo[v] + k * (hi[v] - lo[v]) / system.cells[v]
            pts[:, 1 - v] = t
            pts[:, 2:] = lo[2:]
            faces.append(pts)
    pts = np.concatenate(faces)
    landed = trace(double_gauss, pts, 550.0, ghost=(10, 8))
    xy = landed.rays[landed.valid & on_sensor(double_gauss, landed.rays[:, :2]), :2]
    g = prepared.plan.grid
    col = np.floor(xy[:, 0] / g.pixel_mm + g.width / 2).astype(int)
    row = np.floor(g.height / 2 - xy[:, 1] / g.pixel_mm).astype(int)
    ok = (col >= 0) & (col < g.width) & (row >= 0) & (row < g.height)
    seam = np.zeros((g.height, g.width), dtype=bool)
    seam[row[ok], col[ok]] = True
    lum_exact, residual = exact.mean(axis=-1), np.abs(per_light - exact).mean(axis=-1)
    lit = lum_exact > 0.05 * lum_exact.max()
    assert (seam & lit).sum() > 50
    relative = residual / np.maximum(lum_exact, 1e-30)
    assert np.median(relative[seam & lit]) <= 2.0 * np.median(relative[lit & ~seam]) + 1e-3


@pytest.mark.slow
def test_per_light_kernels_meet_the_target_at_every_wavelength(double_gauss):
    """The render's kernels of (2, 0) (once 0.107 px at 550 nm: a validation max of 0.079
    px on 10 000 rays was accepted) within 0.1 px on the held-out rays of every wavelength."""
    d = light_direction(double_gauss, LIGHT) * double_gauss.field_sine
    wls = [440.0, 550.0, 660.0]
    kernels = per_light_kernels(double_gauss, d, [(2, 0)], wls, 0.1)
    for k, wl in enumerate(wls):
        data = heldout(double_gauss, (2, 0), wl, LIGHT)
        err = sensor_errors_px(kernels[f"g2_0_w{k:02d}"], data, double_gauss)
        assert error_stats(err).max_px <= 0.1, wl


@pytest.mark.slow
def test_a_wavelength_where_too_few_rays_land_keeps_the_fitted_pieces(double_gauss,
                                                                     per_light_fits):
    """Refitting pieces where no ray of the light lands (a direction far outside the field)
    keeps each piece as it was instead of failing or fitting noise."""
    system, _ = per_light_fits[(10, 8)]
    kept = refit_partition(system, double_gauss, (10, 8), 600.0, np.array([5.0, 5.0]),
                           system.pieces[0].roles)
    assert all(a is b for a, b in zip(kept.pieces, system.pieces, strict=True))


def test_per_light_kernel_degree_follows_the_target(double_gauss):
    d = np.array([0.1, 0.05])
    _, loose = per_light_system(double_gauss, (10, 6), d, 550.0, 5, 1.0)
    _, tight = per_light_system(double_gauss, (10, 6), d, 550.0, 11, 1.0)
    assert tight < loose


def _cli(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_accuracy_cli_per_light_rows(capsys):
    code, out, err = _cli(capsys, "accuracy", "double-gauss", "--fit-light", "6,3",
                          "--ghosts", "10,6", "--degree", "7", "--quiet")
    assert code == 0, err
    row = [line for line in out.splitlines() if line.strip().startswith("(10, 6)")]
    assert len(row) == 1
    max_px = float(row[0].split()[-3])
    assert max_px <= 0.1


@pytest.mark.parametrize("args", [["--fit-light", "6"], ["--fit-light", "6,95"],
                                  ["--fit-light", "6,3", "--target-px", "-1"],
                                  ["--piecewise", "--max-pieces", "0"]])
def test_accuracy_cli_bad_piecewise_options(capsys, args):
    code, _, err = _cli(capsys, "accuracy", "double-gauss", *args)
    assert code == 2
    assert "Traceback" not in err
    assert len(err.strip().splitlines()[-1]) < 300


def test_per_light_render_of_two_lights_matches_the_exact_render(double_gauss):
    """Several point lights: each renders with its own per-light kernels; the sum matches an
    exact render of both lights, and the layers keep their names."""
    driver = importlib.import_module("flaregen.render.driver")
    options = {"blades": 6, "width": 160, "height": 90, "wavelengths": 1, "layers": 1,
               "method": "raster", "ghosts": ((10, 6),), "ghosts_only": True}
    lights = [PointLight(6.0, 3.0), PointLight(-4.0, 2.0, 0.5)]
    exact = driver.render_scene(double_gauss, lights, exact=True, **options)
    both = driver.render_scene(double_gauss, lights, piecewise=True, **options)
    assert both.metadata["fitted_kernels"] == "per-light"  # --piecewise's pick for lights
    assert compare_images(both.image, exact.image).cosine >= 0.9995
    np.testing.assert_allclose(both.image.sum(), exact.image.sum(), rtol=2e-3)
    assert list(both.layers) == list(exact.layers)
    assert both.stats["evaluated"] == sum(j["evaluated"] for j in both.stats["per_job"])


@pytest.mark.slow
def test_piecewise_render_of_an_image_source_matches_the_exact_render(doublet):
    """An image source takes pieces over positions and directions; its ghosts match an
    exact render."""
    driver = importlib.import_module("flaregen.render.driver")
    w = 32
    h = round(w * doublet.sensor.height_px / doublet.sensor.width_px)
    source = np.zeros((h, w, 3))
    source[h // 3, 3 * w // 4] = 1.0
    source[3 * h // 4, w // 5] = (0.2, 0.5, 1.0)  # far apart: the kernels need direction
    options = {"width": 192, "wavelengths": 1, "ghosts_only": True, "samples": 64}
    exact = driver.render_scene(doublet, source, exact=True, **options)
    pieces = driver.render_scene(doublet, source, piecewise=True, **options)
    assert pieces.metadata["fitted_kernels"] == "pieces"
    assert pieces.metadata["method"] == "raster"
    assert compare_images(pieces.image, exact.image).cosine >= 0.9995
    np.testing.assert_allclose(pieces.image.sum(), exact.image.sum(), rtol=2e-3)


def test_render_per_light_refuses_what_it_cannot_serve(double_gauss):
    driver = importlib.import_module("flaregen.render.driver")
    lights = [PointLight(1, 1), PointLight(2, 2)]
    with pytest.raises(OptionError, match="exactly one point light"):
        driver.prepare_render(double_gauss, lights, per_light=True, wavelengths=1)
    with pytest.raises(OptionError, match="target-px"):
        driver.prepare_render(double_gauss, lights[0], per_light=True, target_px=0.0)


def test_generate_per_light_writes_pupil_kernels(capsys, tmp_path):
    code, out, err = _cli(capsys, "generate", "doublet", "--fit-light", "3,2",
                          "--wavelengths", "2", "--out", str(tmp_path))
    assert code == 0, err
    assert "generated 8 " in out  # primary and three ghosts at two wavelengths
    units = [p for p in tmp_path.glob("u_*.cpp")]
    assert units and (tmp_path / "registry.cpp").is_file()
    code, _, err = _cli(capsys, "generate", "doublet", "--fit-light", "3,2", "--refit",
                        "--out", str(tmp_path))
    assert code == 2 and "drop" in err


def test_generate_piecewise_writes_kernels_over_the_whole_domain(capsys, tmp_path, doublet):
    code, out, err = _cli(capsys, "generate", "doublet", "--piecewise", "--wavelengths", "1",
                          "--target-px", "0.5", "--quiet", "--out", str(tmp_path))
    assert code == 0, err
    assert "generated 4 " in out  # primary and three ghosts
    code, _, err = _cli(capsys, "generate", "doublet", "--piecewise", "--fit-light", "3,2",
                        "--out", str(tmp_path))
    assert code == 2 and "not allowed with" in err
