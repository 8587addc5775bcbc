"""The raster method: energy against independent figures and the splat estimate, agreement
with the exact tracer, no noise, layers, half-float output, threads, SIGINT."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import flaregen as fg
from flaregen.render import PointLight, compare_images, render_scene
from flaregen.render.exposure import pixel_scale
from flaregen.render.images import read_exr_layers, write_exr
from flaregen.render.spectrum import channel_weights, rgb_to_spectra

LIGHT = PointLight(2.0, -1.0, 3.0)


def _landing_fraction(lens, ghost, wl, light, width, height, n=1_000_000):
    """Exact-tracer fraction of the entrance disc whose rays land in the image (independent
    of the renderer)."""
    rng = np.random.default_rng(3)
    r = lens.entrance_radius * np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0, 2 * np.pi, n)
    d = light.direction()
    rays = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, d[0]), np.full(n, d[1])])
    res = fg.trace(lens, rays, wl, ghost=ghost)
    pixel = lens.sensor.width_mm / width
    lands = res.valid & (np.abs(res.rays[:, 0]) <= width / 2 * pixel) & (
        np.abs(res.rays[:, 1]) <= height / 2 * pixel)
    return lands.mean(), d[2]


def test_raster_energy_is_fresnel_product_times_entering_power_and_the_splat_estimate(doublet):
    ghost, wl = (2, 0), 550.0
    options = {"width": 480, "height": 270, "wavelengths": 1, "ghosts_only": True,
               "ghosts": (ghost,), "degree": 5, "lambert": False, "gamut_fix": False,
               "fresnel": "normal"}  # the expected figure is the normal-incidence product
    raster = render_scene(doublet, LIGHT, method="raster", **options).image.sum()
    splat = render_scene(doublet, LIGHT, method="splat", samples=400_000, **options).image.sum()
    fraction, cos_in = _landing_fraction(doublet, ghost, wl, LIGHT, 480, 270)
    weights = channel_weights([wl])
    spectrum = rgb_to_spectra([[LIGHT.intensity] * 3], weights)[0, 0]
    expected = spectrum * weights[0].sum() * cos_in * fg.path_transmission(doublet, ghost, wl) \
        * fraction
    assert raster == pytest.approx(expected, rel=0.01)
    assert raster == pytest.approx(splat, rel=0.01)


@pytest.fixture(scope="module")
def dg_stopped():
    return {"fstop": 8.0, "blades": 6, "width": 160, "height": 90, "wavelengths": 1}


@pytest.mark.slow
def test_raster_matches_a_hundred_times_the_samples_splat(doublet, double_gauss, dg_stopped):
    raster = render_scene(doublet, PointLight(3, 2), method="raster", width=96, height=54,
                          wavelengths=1, ghosts_only=True).image
    splat = render_scene(doublet, PointLight(3, 2), method="splat", width=96, height=54,
                         wavelengths=1, ghosts_only=True, samples=4_000_000).image
    assert compare_images(raster, splat).cosine >= 0.999
    light = PointLight(5, 2.5)
    options = {**dg_stopped, "ghosts_only": True, "ghosts": ((9, 1), (4, 2), (10, 8))}
    raster = render_scene(double_gauss, light, method="raster", **options).image
    splat = render_scene(double_gauss, light, method="splat", samples=8_000_000,
                         **options).image
    assert compare_images(raster, splat).cosine >= 0.999


def test_raster_of_kernels_matches_raster_of_the_exact_tracer(double_gauss, dg_stopped):
    light = PointLight(5, 2.5)
    options = {**dg_stopped, "degree": 5, "ghosts": ((9, 1), (6, 4), (10, 9))}
    poly = render_scene(double_gauss, light, method="raster", **options).image
    exact = render_scene(double_gauss, light, method="raster", exact=True, **options).image
    metrics = compare_images(poly, exact)
    assert metrics.cosine >= 0.999, metrics


def _block_noise(image: np.ndarray, mask: np.ndarray, block: int = 16) -> float:
    """Median over 16x16 blocks inside ``mask`` of the residual std / mean after removing a
    plane (a smooth irradiance gradient is not noise)."""
    lum = image.mean(axis=-1)
    out = []
    yy, xx = np.mgrid[0:block, 0:block]
    design = np.column_stack([np.ones(block * block), xx.ravel(), yy.ravel()])
    for y in range(0, lum.shape[0] - block, block):
        for x in range(0, lum.shape[1] - block, block):
            if not mask[y:y + block, x:x + block].all():
                continue
            v = lum[y:y + block, x:x + block].ravel()
            resid = v - design @ np.linalg.lstsq(design, v, rcond=None)[0]
            out.append(resid.std() / v.mean())
    assert len(out) >= 4, "too few flat blocks to judge"
    return float(np.median(out))


def test_raster_ghost_interiors_are_free_of_noise(double_gauss):
    light = PointLight(4, 2)
    options = {"fstop": 8.0, "width": 480, "height": 270, "wavelengths": 1,
               "ghosts_only": True, "ghosts": ((4, 2),)}
    raster = render_scene(double_gauss, light, method="raster", **options).image
    splat = render_scene(double_gauss, light, method="splat", samples=400_000, **options).image
    lum = raster.mean(axis=-1)
    inner = lum > 0.3 * lum.max()
    for _ in range(6):  # away from the edges
        inner &= np.roll(inner, 1, 0) & np.roll(inner, -1, 0) & np.roll(inner, 1, 1) & \
            np.roll(inner, -1, 1)
    assert _block_noise(raster, inner) <= 0.005
    assert _block_noise(splat, inner) > 0.02  # the sampler, at its default samples, is noisy


def test_layers_sum_to_the_image_and_half_keeps_faint_ghost_pixels(double_gauss, tmp_path):
    result = render_scene(double_gauss, PointLight(5, 2.5), fstop=8.0, blades=6, width=160,
                          height=90, wavelengths=2, layers=4)  # the threads test's kernels
    names = list(result.layers)
    assert names[0] == "primary" and names[-1] == "rest"
    total = np.sum(list(result.layers.values()), axis=0)
    np.testing.assert_allclose(total, result.image, rtol=1e-5, atol=1e-6 * result.image.max())
    scale = pixel_scale(result.image, result.ghost_image)
    path = write_exr(tmp_path / "h.exr", result.image * scale, {"pixel_scale": scale},
                     layers={k: v * scale for k, v in result.layers.items()}, half=True)
    back = read_exr_layers(path)
    for name, layer in result.layers.items():
        if name == "primary":
            continue
        lum = layer.mean(axis=-1)
        if not lum.max() > 0:
            continue
        keep = lum > 1e-3 * lum.max()
        assert np.all(back[name].mean(axis=-1)[keep] > 0), name


def test_one_and_two_threads_give_the_same_image(double_gauss):
    for method in ("raster", "splat"):
        options = {"fstop": 8.0, "blades": 6, "width": 160, "height": 90, "wavelengths": 2,
                   "method": method, "samples": 50_000}
        one = render_scene(double_gauss, PointLight(5, 2.5), threads=1, **options).image
        two = render_scene(double_gauss, PointLight(5, 2.5), threads=2, **options).image
        assert np.abs(one - two).max() <= 1e-6 * np.abs(one).max(), method


def test_point_light_energy_does_not_drift_with_sample_count(doublet):
    options = {"width": 96, "height": 54, "wavelengths": 1, "ghosts": (), "method": "splat",
               "lambert": False, "gamut_fix": False}
    energies = [render_scene(doublet, PointLight(1, 1), samples=n, **options).image.sum()
                for n in (100_000, 10_000_000, 40_000_000)]
    assert max(energies) / min(energies) - 1 < 1e-3, energies


def _cpu_seconds(pid: int) -> float:
    """The user + system CPU time of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_sigint_stops_a_quiet_render_quickly(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    out = tmp_path / "never.exr"
    args = [sys.executable, "-m", "flaregen.cli", "render", "--lens", "doublet", "--light",
            "2,1", "--method", "splat", "--samples", "1000000000", "--wavelengths", "2",
            "--width", "96", "--height", "54", "--quiet", "--out", str(out)]
    warm = subprocess.run([*args[:-9], "--samples", "1000", "--wavelengths", "2", "--width",
                           "96", "--height", "54", "--quiet", "--out",
                           str(tmp_path / "warm.exr")], env=env, capture_output=True,
                          timeout=600, check=False)
    assert warm.returncode == 0, warm.stderr
    # Ctrl-C's default action in the child, even where this process ignores SIGINT (a shell's
    # background job does, and Python then installs no KeyboardInterrupt handler)
    proc = subprocess.Popen(args, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # the kernels are cached: once the child has used more CPU than its import and setup
    # (about 1-2 CPU-s), the native render runs; CPU time, not wall time, so load cannot fool it
    deadline = time.monotonic() + 300
    while _cpu_seconds(proc.pid) < 5.0 and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=30)  # the render itself would take minutes: it stopped on the signal
    assert proc.returncode == 130, proc.stderr.read()
    assert not out.exists() and not list(tmp_path.glob(".never*"))


def test_raster_edge_is_sharp_at_pixel_level(double_gauss):
    """The iris edge of a ghost is anti-aliased over about one pixel, not a grid cell."""
    image = render_scene(double_gauss, PointLight(0, 0), fstop=8.0, blades=6, width=320,
                         height=180, wavelengths=1, ghosts_only=True,
                         ghosts=((9, 1),)).image.mean(axis=-1)
    row = image[90]
    inside = row > 0.9 * row.max()
    edge = np.nonzero(inside)[0]
    assert len(edge) > 10
    left = edge[0]
    ramp = row[left - 4:left + 1] / row[left]
    # from below 10 % to above 90 % within at most two pixels
    partial = np.count_nonzero((ramp > 0.1) & (ramp < 0.9))
    assert partial <= 2, ramp


def test_per_channel_energy_of_the_double_gauss_matches_the_exact_render(double_gauss):
    """The colour balance: kernels (degree 5, clipping at their chosen rims) against the exact
    tracer (clipping at every rim), per RGB channel, within 0.2 % (found: 0.13 % at f/2 off
    axis, where the whole front aperture lets in 15 % more than an on-axis pupil disc and the
    rims clip far out)."""
    options = {"width": 120, "height": 68, "wavelengths": 3, "degree": 5, "method": "raster",
               "ghosts": ((9, 1), (4, 2), (6, 4), (8, 1))}
    light = PointLight(6.0, 3.0)
    poly = render_scene(double_gauss, light, **options).image.sum(axis=(0, 1))
    exact = render_scene(double_gauss, light, exact=True, **options).image.sum(axis=(0, 1))
    np.testing.assert_allclose(poly / exact, 1.0, atol=2e-3)


def test_image_source_ghosts_rasterised_per_block_match_per_pixel(doublet):
    """The bundled spot's ghosts, rasterised per 4x4 block of source pixels (the default) and
    per source pixel: the same image to 1e-4 in cosine and energy, with fewer emitters."""
    driver = importlib.import_module("flaregen.render.driver")
    options = {"width": 240, "ghosts_only": True, "gamut_fix": False, "wavelengths": 3}
    blocks = driver.prepare_render(doublet, **options)
    roles = blocks.plan.emitters["role"]
    assert (roles == 2).sum() < (roles == 1).sum() / 4
    a = driver.render_scene(doublet, **options).image
    b = driver.render_scene(doublet, cluster_px=1, **options).image
    assert compare_images(a, b).cosine >= 0.9999
    assert a.sum() == pytest.approx(b.sum(), rel=1e-4)
