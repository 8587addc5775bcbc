"""Placement in image terms: a light placed by the pixel its image lands on, its colour on
the command line, negative coordinates, and plates of any aspect."""

from __future__ import annotations

import numpy as np
import pytest

import flaregen as fg
from flaregen.cli import main
from flaregen.errors import OptionError
from flaregen.lens.adjust import adjusted, with_aspect
from flaregen.render import render_scene, write_exr
from flaregen.render.images import read_exr_layers
from flaregen.render.scene import light_at_pixel

PRIMARY = {"fstop": 11.0, "wavelengths": 1, "ghosts": (), "starburst": 0.0}


def _centroid(image: np.ndarray) -> tuple[float, float]:
    lum = image.mean(axis=-1)
    y, x = np.unravel_index(lum.argmax(), lum.shape)
    win = lum[y - 3:y + 4, x - 3:x + 4]
    yy, xx = np.mgrid[y - 3:y + 4, x - 3:x + 4]
    return float((win * xx).sum() / win.sum()), float((win * yy).sum() / win.sum())


@pytest.mark.parametrize("x, y", [(240.0, 40.0), (37.5, 150.25)])
def test_a_light_lands_on_the_pixel_it_is_placed_at(double_gauss, x, y):
    lens = adjusted(double_gauss, 11.0)
    light = light_at_pixel(lens, x, y, 320, 180)
    d = light.direction()
    chief = fg.trace(lens, np.array([[0.0, 0.0, d[0], d[1]]]), 550.0, clip=False).rays[0]
    pitch = lens.sensor.width_mm / 320
    assert chief[0] / pitch + 160 - 0.5 == pytest.approx(x, abs=1e-3)
    assert -chief[1] / pitch + 90 - 0.5 == pytest.approx(y, abs=1e-3)
    # the rendered image of the light: its centroid there (coma moves it a little off axis)
    cx, cy = _centroid(render_scene(double_gauss, light, width=320, **PRIMARY).image)
    assert abs(cx - x) < 0.25 and abs(cy - y) < 0.25


def test_light_px_colour_and_negative_coordinates_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "px.exr"
    base = ["render", "--lens", "double-gauss", "--fstop", "11", "--wavelengths", "12",
            "--ghosts", "10,8", "--width", "160", "--starburst", "0", "--layers", "1",
            "--quiet", "--out", str(out)]
    assert main([*base, "--light-px", "-6,45", "--colour", "1,0.5,0.25"]) == 0
    said = capsys.readouterr().out
    assert "2 paths" in said
    ghost = read_exr_layers(out)["ghost_10_8"].reshape(-1, 3).sum(axis=0)
    assert ghost[0] > ghost[1] > ghost[2] > 0  # a warm light makes a warm ghost
    # the light itself is off the frame's left edge: no primary image in it
    assert read_exr_layers(out)["primary"].max() == 0
    assert main([*base, "--light", "-2.5,-1"]) == 0  # negative angles
    capsys.readouterr()
    for bad, said in ((["--colour", "1,1,1"], "give --light or --light-px"),
                      (["--light", "1,1", "--light", "2,2", "--colour", "1,0,0", "--colour",
                        "0,1,0", "--colour", "0,0,1"], "3 colours for 2 lights"),
                      (["--light-px", "-60,0"], "outside the lens's field")):
        assert main([*base, *bad]) == 2
        assert said in capsys.readouterr().err


def _plate(path, width: int, height: int, spot: tuple[int, int]) -> np.ndarray:
    image = np.zeros((height, width, 3), np.float32)
    image[spot[1], spot[0]] = 50.0
    write_exr(path, image)
    return image


@pytest.mark.parametrize("size", [(64, 64), (96, 40)], ids=["square", "2.4:1"])
def test_a_plate_of_any_aspect_sets_the_frame(double_gauss, tmp_path, size):
    w, h = size
    spot = (w // 4, h // 3)
    path = tmp_path / "plate.exr"
    _plate(path, w, h, spot)
    result = render_scene(double_gauss, str(path), width=2 * w, **PRIMARY)
    assert result.image.shape == (2 * h, 2 * w, 3)
    cx, cy = _centroid(result.image)  # the spot's own image, twice the plate's resolution
    assert abs(cx - (2 * spot[0] + 0.5)) < 0.6 and abs(cy - (2 * spot[1] + 0.5)) < 0.6
    with pytest.raises(OptionError, match=f"a height of {2 * h}"):
        render_scene(double_gauss, str(path), width=2 * w, height=2 * h + 20, **PRIMARY)


def test_a_taller_sensor_widens_the_field(double_gauss):
    square = with_aspect(double_gauss, 100, 100)
    assert square.sensor.height_px == square.sensor.width_px
    assert square.field_angle_deg > double_gauss.field_angle_deg
    wide = with_aspect(double_gauss, 239, 100)
    assert wide.field_angle_deg == double_gauss.field_angle_deg
    assert with_aspect(double_gauss, 16, 9) is double_gauss
