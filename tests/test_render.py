"""The renderer: EXR output, agreement with the exact-tracer render, energy conservation,
iris shape, determinism and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import flaregen as fg
from flaregen.cli import main
from flaregen.domain import on_sensor
from flaregen.errors import ImageError, OptionError
from flaregen.render import (
    PointLight,
    compare_images,
    read_exr,
    read_exr_header,
    render_scene,
    write_exr,
)
from flaregen.render.spectrum import channel_weights, rgb_to_spectra

SMALL = {"width": 192, "height": 108, "wavelengths": 3, "samples": 20000}
SPLAT = {**SMALL, "method": "splat"}


def test_rendered_exr_reads_back_with_size_and_metadata(tmp_path):
    result = render_scene("doublet", None, **SMALL)
    path = write_exr(tmp_path / "flare.exr", result.image, result.metadata)
    image = read_exr(path)
    assert image.shape == (108, 192, 3) and image.dtype == np.float32
    np.testing.assert_array_equal(image, result.image)
    header = read_exr_header(path)
    assert header["flaregen_lens"] == "doublet"
    assert header["flaregen_paths"] == "primary;1,0;2,0;2,1"
    assert header["flaregen_wavelengths_nm"] == "440,550,660"
    assert header["flaregen_samples"] == 20000  # numbers stay numbers
    assert header["flaregen_form"] == "horner"
    assert image.max() > 0 and np.isfinite(image).all()


def test_same_seed_same_image_other_seed_other_noise():
    a = render_scene("doublet", PointLight(2, 1), **SPLAT).image
    b = render_scene("doublet", PointLight(2, 1), **SPLAT).image
    c = render_scene("doublet", PointLight(2, 1), seed=5, **SPLAT).image
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert compare_images(c, a).cosine > 0.99


def test_polynomial_render_agrees_with_exact_render():
    """Same scene and the same samples (full pupil, so both draw identical positions)."""
    options = {"width": 96, "height": 54, "wavelengths": 3, "samples": 60000, "degree": 5,
               "ghosts_only": True, "restrict_pupil": False, "method": "splat"}
    light = PointLight(2.0, 1.5)
    poly = render_scene("doublet", light, **options)
    exact = render_scene("doublet", light, exact=True, **options)
    metrics = compare_images(poly.image, exact.image)
    assert exact.metadata["mode"] == "exact"
    assert metrics.cosine >= 0.99, metrics
    # found: cosine about 0.9999, L-infinity about 1 % of the image maximum
    assert metrics.linf <= 0.05 * metrics.reference_max, metrics


def test_vignetting_rims_make_polynomial_renders_match_exact_ones(double_gauss):
    """On the double Gauss the element rims clip many rays besides the stop (39 % of the light
    of ghost (9, 1) when only the stop clipped); the kernels output the squared radius at the
    vignetting rims and the renderer clips there, so energy and image match the exact render."""
    light = PointLight(6.0, 3.0)
    for ghosts_only in (False, True):
        options = {"width": 160, "height": 90, "wavelengths": 1, "samples": 100000,
                   "degree": 5, "restrict_pupil": False, "ghosts": () if not ghosts_only
                   else ((9, 1),), "ghosts_only": ghosts_only, "method": "splat"}
        poly = render_scene(double_gauss, light, **options).image
        exact = render_scene(double_gauss, light, exact=True, **options).image
        assert poly.sum() == pytest.approx(exact.sum(), rel=0.02)
        assert compare_images(poly, exact).cosine >= 0.99


def test_ghost_energy_is_fresnel_product_times_entering_energy(doublet):
    ghost, wl, intensity, angle = (2, 0), 550.0, 3.0, (2.0, -1.0)
    light = PointLight(*angle, intensity)
    options = {"width": 480, "height": 270, "wavelengths": 1, "samples": 400000,
               "ghosts_only": True, "ghosts": (ghost,), "degree": 5, "lambert": False,
               "gamut_fix": False, "method": "splat", "fresnel": "normal"}
    total = render_scene(doublet, light, **options).image.sum()
    full_pupil = render_scene(doublet, light, restrict_pupil=False, **options).image.sum()
    # independent expectation: exact-tracer fraction of the entrance disc that lands
    rng = np.random.default_rng(3)
    n = 2_000_000
    r = doublet.entrance_radius * np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0, 2 * np.pi, n)
    d = light.direction()
    rays = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, d[0]),
                            np.full(n, d[1])])
    res = fg.trace(doublet, rays, wl, ghost=ghost)
    pixel = doublet.sensor.width_mm / 480
    half = np.array([240 * pixel, 135 * pixel])
    lands = res.valid & (np.abs(res.rays[:, 0]) <= half[0]) & (np.abs(res.rays[:, 1]) <= half[1])
    fraction = lands.mean()
    sigma = math.sqrt(fraction * (1 - fraction) / n)
    weights = channel_weights([wl])
    spectrum = rgb_to_spectra([[intensity] * 3], weights)[0, 0]
    expected = (spectrum * weights[0].sum() * d[2] * fg.path_transmission(doublet, ghost, wl)
                * fraction)
    tolerance = 0.02 + 4 * sigma / fraction
    assert total == pytest.approx(expected, rel=tolerance)
    assert full_pupil == pytest.approx(expected, rel=tolerance + 0.02)


def _edge_radius_harmonics(image: np.ndarray) -> dict[int, float]:
    """Angular profile r(phi) of a ghost's edge, normalised Fourier amplitudes."""
    lum = image.mean(axis=-1)
    on = lum > 0.5 * np.percentile(lum[lum > 0], 75)
    ys, xs = np.nonzero(on)
    cy, cx = ys.mean(), xs.mean()
    angle = np.arctan2(ys - cy, xs - cx)
    radius = np.hypot(ys - cy, xs - cx)
    bins = np.linspace(-np.pi, np.pi, 181)
    which = np.digitize(angle, bins) - 1
    edge = np.array([np.percentile(radius[which == b], 99) for b in range(180)])
    spectrum = np.abs(np.fft.rfft(edge)) / len(edge) / edge.mean()
    return {k: float(spectrum[k]) for k in range(1, 13)}


def test_six_blade_iris_gives_hexagonal_ghosts_on_the_double_gauss(double_gauss):
    options = {"width": 320, "height": 180, "wavelengths": 1, "samples": 300000,
               "ghosts_only": True, "ghosts": ((9, 1),)}
    hexagon = _edge_radius_harmonics(render_scene(double_gauss, PointLight(0, 0), blades=6,
                                                  **options).image)
    circle = _edge_radius_harmonics(render_scene(double_gauss, PointLight(0, 0), blades=0,
                                                 **options).image)
    others = max(v for k, v in hexagon.items() if k not in (6, 12))
    # a regular hexagon's edge radius a / cos(phi - 30 deg) has a 6-fold harmonic of ~2 %
    assert hexagon[6] > 0.01 and hexagon[6] > 4 * others, hexagon
    assert circle[6] < 0.2 * hexagon[6], circle


def _main_share(stats) -> float:
    ghosts = [j for j in stats["per_job"] if j["path"] is not None]
    return sum(j["landed"] for j in ghosts) / sum(j["evaluated"] for j in ghosts)


def test_sampling_keeps_most_ghost_samples_on_the_sensor():
    restricted = render_scene("doublet", PointLight(3, 2), **SPLAT).stats
    full = render_scene("doublet", PointLight(3, 2), restrict_pupil=False, **SPLAT).stats
    assert _main_share(restricted) > 0.6
    assert _main_share(full) < 0.1  # 1-9 % land when the whole pupil is sampled


def test_bad_render_input(tmp_path, doublet):
    with pytest.raises(OptionError, match="outside the lens's field"):
        render_scene(doublet, PointLight(30, 0), **SMALL)
    with pytest.raises(OptionError, match="wavelengths"):
        render_scene(doublet, PointLight(1, 0), **{**SMALL, "wavelengths": 0})
    not_exr = tmp_path / "not.exr"
    not_exr.write_text("hello")
    with pytest.raises(ImageError, match="not a readable OpenEXR"):
        render_scene(doublet, not_exr, **SMALL)
    with pytest.raises(ImageError, match="no such image"):
        render_scene(doublet, tmp_path / "missing.exr", **SMALL)
    square = tmp_path / "square.exr"
    write_exr(square, np.ones((50, 50, 3), np.float32))
    with pytest.raises(OptionError, match="another aspect"):  # the frame follows the plate
        render_scene(doublet, square, **SMALL)
    with pytest.raises(ImageError, match="RGB image"):
        render_scene(doublet, np.ones((10, 10)), **SMALL)


def test_cli_render_and_compare(tmp_path, capsys):
    out = tmp_path / "a.exr"
    args = ["render", "--out", str(out), "--width", "192", "--height", "108",
            "--wavelengths", "3", "--samples", "20000", "--quiet", "--lens", "doublet",
            "--method", "splat"]
    assert main(args) == 0
    assert out.exists() and out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    assert main([*args[:2], str(tmp_path / "b.exr"), *args[3:], "--seed", "1"]) == 0
    capsys.readouterr()
    diff = tmp_path / "d.exr"
    assert main(["compare", str(out), str(tmp_path / "b.exr"), "--diff", str(diff)]) == 0
    text = capsys.readouterr().out
    assert "cosine" in text and "L-infinity" in text and diff.exists()
    assert read_exr(diff).shape == (108, 192, 3)


@pytest.mark.parametrize("argv,fragment", [
    (["render", "--light", "40,0", "--quiet"], "outside the lens's field"),
    (["render", "--source", "nope.exr", "--quiet"], "no such image"),
    (["render", "--wavelengths", "0"], "wavelengths must be an integer in 1..64"),
    (["compare", "x.exr", "y.exr"], "no such image"),
])
def test_cli_render_errors_are_one_line(argv, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors exit 2 with a usage line
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err


def test_on_sensor_helper_matches_sensor_size(doublet):
    half_w, half_h = doublet.sensor.width_mm / 2, doublet.sensor.height_mm / 2
    pts = np.array([[half_w - 1e-9, 0.0], [0.0, half_h + 1e-9], [np.nan, 0.0]])
    assert list(on_sensor(doublet, pts)) == [True, False, False]
