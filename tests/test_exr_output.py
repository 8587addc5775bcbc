"""EXR output a compositor reads: layer.channel names in the file's own bytes (and oiiotool's
view where installed), half floats that keep every layer's light, metadata consistent with
the stored pixels, compressions and colour spaces with their chromaticities."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from flaregen import __version__
from flaregen.cli import main
from flaregen.render import PointLight, render_scene
from flaregen.render.colorspace import conversion_matrix
from flaregen.render.images import half_holds, read_exr, read_exr_layers, tone_map
from flaregen.render.png import decode_png
from tests.exrheader import raw_header

SCENE = {"fstop": 11.0, "blades": 6, "coating": "mixed", "starburst": 1e-3, "width": 240,
         "wavelengths": 3, "ghosts": ((10, 8), (4, 0), (2, 0), (9, 1), (4, 2)), "layers": 2}
# the ACES documentation's Rec.709 (D65) -> ACEScg (AP1, ACES white, Bradford) matrix
PUBLISHED_709_TO_ACESCG = np.array([[0.6131, 0.3395, 0.0474],
                                    [0.0702, 0.9164, 0.0134],
                                    [0.0206, 0.1096, 0.8698]])
AP1 = (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767)


@pytest.fixture(scope="module")
def result(double_gauss):
    return render_scene(double_gauss, PointLight(5, 2.5), **SCENE)


@pytest.fixture(scope="module")
def saved(result, tmp_path_factory):
    folder = tmp_path_factory.mktemp("exr")
    return {"float": result.save(folder / "float.exr"),
            "half": result.save(folder / "half.exr", half=True)}


def test_layers_are_named_layer_dot_channel_in_the_files_bytes(result, saved):
    names = list(result.layers)
    assert names[0] == "primary" and names[-1] == "rest" and len(names) == 4
    channels = raw_header(saved["float"].exr)["channels"][1]
    expected = {"R", "G", "B"} | {f"{n}.{c}" for n in names for c in "RGB"}
    assert set(channels) == expected
    assert set(channels.values()) == {"float"}


@pytest.mark.skipif(shutil.which("oiiotool") is None, reason="oiiotool is not installed")
def test_oiiotool_sees_the_layers_and_their_pixel_types(result, saved):
    text = subprocess.run(["oiiotool", "--info", "-v", str(saved["half"].exr)],
                          capture_output=True, text=True, check=True, timeout=60).stdout
    listed = next(line for line in text.splitlines() if "channel list:" in line)
    assert listed.split(":", 1)[1].strip().startswith("R (float), G (float), B (float)")
    for name in result.layers:
        kind = "float" if name in saved["half"].float_layers else "half"
        assert f"{name}.R ({kind}), {name}.G ({kind}), {name}.B ({kind})" in listed
    assert ".RGB" not in listed


def test_half_keeps_every_layers_energy(result, saved):
    half = saved["half"]
    scale = half.pixel_scale
    back = read_exr_layers(half.exr)
    types = raw_header(half.exr)["channels"][1]
    for name, layer in {"": result.image, **result.layers}.items():
        stored = layer.astype(np.float64) * scale
        kept = back[name].astype(np.float64).sum() / stored.sum()
        assert kept == pytest.approx(1.0, abs=1e-3), name
        kind = types[f"{name}.R" if name else "R"]
        assert kind == ("float" if (name or "RGB") in half.float_layers else "half")
        # a layer goes out as float only where half floats cannot hold it
        assert (kind == "float") == (np.abs(stored).max() > 65504 or not half_holds(stored))
    assert "primary" in half.float_layers  # the light's core: far beyond 65504 at this scale
    assert all(types[f"{n}.R"] == "half" for n in result.layers if n.startswith("ghost_"))
    header = raw_header(half.exr)
    assert header["flaregen_float_layers"][1] == ",".join(half.float_layers)


def test_metadata_has_one_prefix_and_the_exposure_of_the_stored_pixels(result, saved):
    header = raw_header(saved["float"].exr)
    assert not [k for k in header if k.startswith("flaregen_flaregen")]
    assert header["flaregen_version"] == ("string", __version__)
    scale, ev = header["flaregen_pixel_scale"][1], header["flaregen_exposure_ev"][1]
    assert scale == saved["float"].pixel_scale and np.log2(scale) == round(np.log2(scale))
    # the PNG is the tone curve of the stored pixels at the recorded exposure
    png = np.rint(decode_png(saved["float"].png.read_bytes(), "preview", 4096) * 255)
    again = tone_map(read_exr(saved["float"].exr), 2.0 ** ev)
    assert np.abs(png.astype(int) - again.astype(int)).max() <= 1
    assert -4 < ev < 4  # the ghosts' peak near 1 after the scale: a small exposure


def test_compressions_and_acescg(result, tmp_path):
    for name in ("piz", "dwaa", "none"):
        out = result.save(tmp_path / f"{name}.exr", png=False, compression=name)
        assert raw_header(out.exr)["compression"][1] == name
    rec = result.save(tmp_path / "rec.exr", png=False)
    aces = result.save(tmp_path / "aces.exr", png=False, colorspace="acescg")
    np.testing.assert_allclose(raw_header(rec.exr)["chromaticities"][1],
                               (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290), atol=1e-7)
    np.testing.assert_allclose(raw_header(aces.exr)["chromaticities"][1], AP1, atol=1e-7)
    np.testing.assert_allclose(conversion_matrix("acescg"), PUBLISHED_709_TO_ACESCG, atol=1e-4)
    a, r = read_exr_layers(aces.exr), read_exr_layers(rec.exr)
    for name in r:
        expected = r[name].astype(np.float64) @ PUBLISHED_709_TO_ACESCG.T
        np.testing.assert_allclose(a[name], expected, rtol=2e-4, atol=2e-4 * expected.max())
    white = np.ones((1, 1, 3)) @ conversion_matrix("acescg").T
    np.testing.assert_allclose(white, 1.0, atol=1e-12)  # white stays white


def test_half_holds_refuses_what_half_floats_lose():
    ramp = np.linspace(0.0, 1.0, 300, dtype=np.float32).reshape(10, 10, 3)
    assert half_holds(ramp)
    assert not half_holds(ramp * 70000.0)          # beyond the largest half
    faint = ramp.copy()
    faint[0, 0, 0] = 3e-4                          # not faint against its peak of 1
    assert half_holds(faint)
    assert not half_holds(ramp * 1e-9)             # flushed to zero


def test_cli_writes_the_same_file_as_save(result, saved, tmp_path, capsys):
    out = tmp_path / "cli.exr"
    args = ["render", "--lens", "double-gauss", "--light", "5,2.5", "--fstop", "11",
            "--blades", "6", "--coating", "mixed", "--starburst", "1e-3", "--width", "240",
            "--wavelengths", "3", "--ghosts", "10,8 4,0 2,0 9,1 4,2", "--layers", "2",
            "--half", "--quiet", "--out", str(out)]
    assert main(args) == 0
    said = capsys.readouterr().out
    assert "kept as float" in said and "primary" in said
    header, ours = raw_header(out), raw_header(saved["half"].exr)
    assert header["channels"] == ours["channels"]
    mine, theirs = read_exr_layers(out), read_exr_layers(saved["half"].exr)
    for name in theirs:
        np.testing.assert_allclose(mine[name], theirs[name], rtol=1e-5, atol=1e-6)


def _tone_reference(image, exposure):
    """The preview's formula written out whole (filmic, then sRGB), one temporary per step."""
    x = np.maximum(image.astype(np.float32), 0.0) * np.float32(exposure)
    x = np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, np.float32(1 / 2.4)) - 0.055)
    return np.clip(np.rint(srgb * 255.0), 0, 255).astype(np.uint8)


def test_tone_map_in_blocks_gives_the_formulas_pixels():
    rng = np.random.default_rng(7)
    image = (rng.standard_normal((150, 37, 3)) * 10.0 ** rng.uniform(-4, 2, (150, 37, 1))
             ).astype(np.float32)  # more rows than a block, negatives, 6 decades
    for exposure in (1.0, 37.5, 1e-3):
        assert np.array_equal(tone_map(image, exposure), _tone_reference(image, exposure))
    assert tone_map(np.zeros((2, 2, 3), np.float32), 5.0).max() == 0  # zero stays black


def test_luminance_and_percentile_are_numpys_to_the_last_bit():
    from flaregen.render.exposure import luminance, percentile

    # (a + b) + c and a + (b + c) differ here: the order must be numpy's
    rgb = np.array([[[2.0 ** 30, 3 * 2.0 ** -25, 3 * 2.0 ** -25]] * 4], np.float32)
    rng = np.random.default_rng(3)
    rgb = np.concatenate([rgb, rng.random((1, 4, 3), np.float32)], axis=1)
    assert np.array_equal(luminance(rgb), rgb.astype(np.float64).mean(axis=-1))
    for n in (1, 2, 3, 10, 1001):
        for q in (0.0, 37.3, 50.0, 99.9, 100.0):
            values = rng.standard_normal(n)
            values[: n // 2] = values[0]  # ties
            assert percentile(values.copy(), q) == np.percentile(values, q), (n, q)


def test_zip_level_changes_the_size_not_the_pixels_and_is_restored(tmp_path):
    import ctypes

    import OpenEXR

    from flaregen.render.exr_zip import zip_level
    from flaregen.render.images import write_exr

    y, x = np.mgrid[0:96, 0:128] / 40.0  # smooth, as renders are: the deflate level matters
    image = np.stack([np.exp(-(x - 1.5) ** 2 - y ** 2), np.exp(-x ** 2 - (y - 1.0) ** 2),
                      np.sin(x * y) ** 2], axis=-1).astype(np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    get = ctypes.CDLL(OpenEXR.__file__).exr_get_default_zip_compression_level
    before = ctypes.c_int()
    get(ctypes.byref(before))
    sizes = {}
    for level in (1, 9):
        with zip_level(OpenEXR, level), OpenEXR.File(header, {"RGB": image}) as f:
            f.write(str(tmp_path / f"z{level}.exr"))
        sizes[level] = (tmp_path / f"z{level}.exr").stat().st_size
        back = read_exr(tmp_path / f"z{level}.exr")
        assert np.array_equal(back.view(np.uint32), image.view(np.uint32))
    assert sizes[9] < sizes[1]
    ours = write_exr(tmp_path / "ours.exr", image)
    assert np.array_equal(read_exr(ours).view(np.uint32), image.view(np.uint32))
    after = ctypes.c_int()
    get(ctypes.byref(after))
    assert after.value == before.value
