"""The iris texture: image files read back exactly, bad files refused in one line, and the
rendered power of a ghost through a textured iris against an exact-tracer Monte Carlo."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import flaregen as fg
from flaregen.errors import ImageError
from flaregen.lens.adjust import with_fstop
from flaregen.render import PointLight, render_scene
from flaregen.render.images import write_exr
from flaregen.render.texture import iris_texture, read_texture

from .pngfile import png_bytes
from .reference import front_aperture_rays

LIGHT = PointLight(6.0, 3.0, 3.0)


def _png(pixels: np.ndarray, colour: int, depth: int) -> bytes:
    """A PNG written from the specification (filter type = row index mod 5)."""
    return png_bytes(pixels, colour, depth)


@pytest.mark.parametrize(("colour", "depth", "channels"),
                         [(0, 8, 1), (0, 16, 1), (2, 8, 3), (4, 8, 2), (6, 16, 4)])
def test_png_textures_read_back_exactly(tmp_path, colour, depth, channels):
    rng = np.random.default_rng(colour + depth)
    top = 65535 if depth == 16 else 255
    pixels = rng.integers(0, top + 1, size=(13, 17, channels))
    path = tmp_path / "t.png"
    path.write_bytes(_png(pixels, colour, depth))
    grey = pixels[..., :3].mean(axis=-1) if channels >= 3 else pixels[..., 0]
    assert np.allclose(read_texture(path), grey / top, atol=1e-6)


def test_exr_texture_is_its_clipped_luminance(tmp_path):
    img = np.zeros((8, 8, 3), np.float32)
    img[:, 4:] = 2.0
    img[:, :4, 1] = 0.3
    write_exr(tmp_path / "t.exr", img)
    tex = read_texture(tmp_path / "t.exr")
    assert np.allclose(tex[:, 4:], 1.0) and np.allclose(tex[:, :4], 0.1)


@pytest.mark.parametrize(("content", "message"), [
    (None, "no such file"),
    (b"hello", "not a PNG or OpenEXR"),
    (b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\x0dIHDR", "truncated"),
    ("palette", "needs a PLTE chunk"),
    ("black", "black everywhere"),
])
def test_bad_texture_files_are_refused_with_their_name(tmp_path, content, message):
    path = tmp_path / "bad.png"
    if content == "palette":
        path.write_bytes(png_bytes(np.zeros((4, 4, 1)), 3, 8))  # no PLTE chunk
    elif content == "black":
        path.write_bytes(_png(np.zeros((4, 4, 1)), 0, 8))
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(ImageError, match=message) as info:
        read_texture(path)
    assert "bad.png" in str(info.value) and "\n" not in str(info.value)


def test_cli_refuses_a_bad_texture_in_one_line(tmp_path):
    bad = tmp_path / "dust.png"
    bad.write_bytes(b"not an image")
    proc = subprocess.run([sys.executable, "-m", "flaregen.cli", "render", "--lens", "doublet",
                           "--iris-texture", str(bad), "--out", str(tmp_path / "f.exr"),
                           "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "dust.png" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "f.exr").exists()


def _ramp(size: int = 512) -> np.ndarray:
    """Transmission 0.5 + 0.4 x / R over the iris square (linear: bilinear lookups are exact)."""
    x = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    return np.broadcast_to(0.5 + 0.4 * x[None, :], (size, size)).astype(np.float32)


def _textured_fraction(lens, ghost, width, height, n=1_000_000):
    """Exact-tracer Monte Carlo: mean over the whole front aperture of [lands in the image]
    times the ramp at every stop crossing, and the same without the ramp."""
    rays, _ = front_aperture_rays(lens, LIGHT.direction(), n, np.random.default_rng(9))
    res = fg.trace(lens, rays, 550.0, ghost=ghost)
    pixel = lens.sensor.width_mm / width
    lands = res.valid & (np.abs(res.rays[:, 0]) <= width / 2 * pixel) & (
        np.abs(res.rays[:, 1]) <= height / 2 * pixel)
    radius = lens.surfaces[lens.stop_index].semi_aperture
    ramp = np.prod(0.5 + 0.4 * res.stop_points[lands, :, 0] / radius, axis=1)
    return ramp.sum() / n, lands.sum() / n


@pytest.mark.parametrize("method", ["raster", "splat"])
@pytest.mark.parametrize("ghost", [None, (4, 2)])
def test_textured_iris_power_matches_the_exact_tracer(double_gauss, tmp_path, method, ghost):
    path = tmp_path / "ramp.exr"
    write_exr(path, np.repeat(_ramp()[..., None], 3, axis=-1))
    options = {"width": 320, "height": 180, "wavelengths": 1, "degree": 5, "lambert": False,
               "gamut_fix": False, "fstop": 4.0, "blades": 0, "fresnel": "normal",
               "ghosts": () if ghost is None else (ghost,),
               "ghosts_only": ghost is not None, "method": method, "samples": 1_000_000}
    clean = render_scene(double_gauss, LIGHT, **options).image.sum()
    textured = render_scene(double_gauss, LIGHT, iris_texture=str(path), **options).image.sum()
    expected, landing = _textured_fraction(with_fstop(double_gauss, 4.0), ghost,
                                           320, 180)
    assert textured / clean == pytest.approx(expected / landing, rel=0.005)


def test_dust_is_seeded_and_reaches_the_starburst(double_gauss):
    a, b = iris_texture(None, 40, seed=1), iris_texture(None, 40, seed=2)
    assert a.shape == (1024, 1024) and 0.0 < a.min() < 1.0 and a.max() == 1.0
    assert np.array_equal(a, iris_texture(None, 40, seed=1)) and not np.array_equal(a, b)
    assert iris_texture(None, 0) is None
    options = {"width": 160, "height": 90, "wavelengths": 2, "blades": 6, "starburst": 0.2,
               "ghosts": ()}
    clean = render_scene(double_gauss, LIGHT, **options).image
    dusty = render_scene(double_gauss, LIGHT, dust=40, **options).image
    assert not np.allclose(clean, dusty)
