"""The light that really enters: rendered energies against a brute-force trace of the whole
front aperture (tests/reference.py: the exact Python tracer on a jittered grid over the front
element, no renderer or domain code), off axis and stopped down, by the kernels and by the
native exact tracer (``--exact``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import flaregen as fg
from flaregen.render import PointLight, render_scene

from .reference import reference_power

WIDTH, HEIGHT = 240, 135
LIGHT = PointLight(5.0, 2.5)  # the default scene's light
# the five ghosts that put the most light on the image at f/8 (brute force over every ghost
# of the bare lens at 550 nm); (6, 4) crosses the stop three times, and at f/16 no ray
# passes all three crossings
BRIGHT = ((2, 0), (4, 2), (10, 8), (8, 6), (6, 4))
OPTIONS = {"width": WIDTH, "height": HEIGHT, "wavelengths": 1, "blades": 0, "lambert": False,
           "gamut_fix": False, "fresnel": "normal", "starburst": 0.0, "layers": 8}


@pytest.fixture(scope="module")
def lens():
    return fg.load_lens("double-gauss")


def _reference_power(lens, ghost, fstop: float, light: PointLight) -> float:
    return reference_power(lens, ghost, fstop, light, WIDTH, HEIGHT)


@pytest.fixture(scope="module")
def reference(lens):
    """Brute-force powers per (path, f-number, light)."""
    cases = [(None, 8.0, LIGHT), (None, 16.0, LIGHT), (None, 11.0, LIGHT),
             (None, 11.0, PointLight(0.0, 0.0))]
    cases += [(g, n, LIGHT) for g in BRIGHT for n in (8.0, 11.0, 16.0)]
    return {(g, n, (c.theta_x_deg, c.theta_y_deg)): _reference_power(lens, g, n, c)
            for g, n, c in cases}


@pytest.fixture(scope="module", params=[False, True], ids=["kernels", "exact"])
def rendered(request, lens):
    """Rendered layer energies per (layer, f-number, light), by the default kernels or by
    the native exact tracer."""
    out = {}
    for fstop, light in ((8.0, LIGHT), (16.0, LIGHT), (11.0, LIGHT),
                         (11.0, PointLight(0.0, 0.0))):
        result = render_scene(lens, light, fstop=fstop, ghosts=BRIGHT, exact=request.param,
                              **OPTIONS)
        for name, layer in result.layers.items():
            out[(name, fstop, (light.theta_x_deg, light.theta_y_deg))] = float(layer.sum())
    return out


def _layer(ghost) -> str:
    return "primary" if ghost is None else "ghost_" + "_".join(map(str, ghost))


def test_the_reference_halves_the_light_per_stop(reference):
    """The brute force itself obeys the textbook law: two stops, a quarter of the light."""
    at = (5.0, 2.5)
    assert reference[(None, 8.0, at)] / reference[(None, 16.0, at)] == pytest.approx(4.0,
                                                                                     rel=0.01)


def test_stopping_down_two_stops_quarters_the_lights_image(rendered, reference):
    at = (5.0, 2.5)
    ratio = rendered[("primary", 8.0, at)] / rendered[("primary", 16.0, at)]
    assert ratio == pytest.approx(reference[(None, 8.0, at)] / reference[(None, 16.0, at)],
                                  rel=0.03)


@pytest.mark.parametrize("ghost", BRIGHT)
def test_bright_ghosts_stop_down_as_the_whole_aperture_says(rendered, reference, ghost):
    """Off axis at f/16 these ghosts keep what the brute force keeps of their f/8 light: a
    quarter to two fifths, or nothing (an on-axis pupil disc lost (2, 0) and (4, 2) whole)."""
    at = (5.0, 2.5)
    got = rendered[(_layer(ghost), 16.0, at)] / rendered[(_layer(ghost), 8.0, at)]
    expected = reference[(ghost, 16.0, at)] / reference[(ghost, 8.0, at)]
    assert got == pytest.approx(expected, rel=0.10, abs=1e-4)


def test_the_lights_off_axis_share(rendered, reference):
    key = ("primary", 11.0)
    got = rendered[(*key, (5.0, 2.5))] / rendered[(*key, (0.0, 0.0))]
    expected = reference[(None, 11.0, (5.0, 2.5))] / reference[(None, 11.0, (0.0, 0.0))]
    assert expected > 0.98  # nearly all of the light still gets through at 5.6 degrees
    assert got == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("ghost", [None, *BRIGHT])
def test_energies_at_f11_off_axis(rendered, reference, ghost):
    got = rendered[(_layer(ghost), 11.0, (5.0, 2.5))]
    assert got == pytest.approx(reference[(ghost, 11.0, (5.0, 2.5))], rel=0.02)


def test_ghosts_keep_their_whole_iris_shape_off_axis(lens):
    """At f/11 no rim of the double Gauss cuts ghost (8, 6) at the default light: its image
    is a whole hexagon (6-fold symmetric edge between apothem and circumradius), not the cut
    of an entrance disc (a cat's eye)."""
    image = render_scene(lens, LIGHT, fstop=11.0, blades=6, ghosts=((8, 6),), ghosts_only=True,
                         width=480, height=270, wavelengths=1).image.mean(axis=-1)
    on = image > 0.5 * image.max()
    ys, xs = np.nonzero(on)
    cy, cx = ys.mean(), xs.mean()
    angle = np.arctan2(ys - cy, xs - cx)
    radius = np.hypot(ys - cy, xs - cx)
    bins = np.digitize(angle, np.linspace(-np.pi, np.pi, 73)) - 1
    edge = np.array([radius[bins == b].max() for b in range(72)])
    # a regular hexagon's edge radius varies between its apothem and its circumradius
    assert edge.max() / edge.min() == pytest.approx(1 / math.cos(math.pi / 6), abs=0.04)
    harmonics = np.abs(np.fft.rfft(edge)) / edge.mean()
    assert harmonics[6] > 3 * max(harmonics[1], harmonics[2], harmonics[3])


@pytest.mark.parametrize("ghost, fstop, light",
                         [(None, 8.0, LIGHT), ((8, 6), 11.0, PointLight(0.0, 0.0))],
                         ids=["primary-f8-off-axis", "ghost-8-6-f11-on-axis"])
def test_the_raster_keeps_the_light_at_a_round_stop(lens, ghost, fstop, light):
    """With the exact tracer (no kernel error), the raster's energy through a round stop
    against a finer brute force (side 2000: within about 1e-4 of its limit): the chords of
    the stop circle lose under 0.25 % (0.17 % and 0.15 % here; 0.34 % each while the
    stop's constraint was |s|^2 - r^2, convex across its edge)."""
    only = () if ghost is None else (ghost,)  # (the primary path is always rendered)
    result = render_scene(lens, light, fstop=fstop, ghosts=only, exact=True, **OPTIONS)
    got = float(result.layers[_layer(ghost)].sum())
    expected = reference_power(lens, ghost, fstop, light, WIDTH, HEIGHT, side=2000)
    assert got == pytest.approx(expected, rel=2.5e-3)
