"""Coatings at the real angle of incidence: the tables against independent thin-film optics,
the kernels' incidence cosines against the exact tracer, and the rendered ghost energy against
an exact-tracer Monte Carlo that weights each ray by its own reflectances."""

from __future__ import annotations

import numpy as np
import pytest

import flaregen as fg
from flaregen.domain import landing_samples
from flaregen.kernels import lens_kernels
from flaregen.lens.adjust import with_fstop
from flaregen.lens.thinfilm import normal_reflectance
from flaregen.path import path_events, reflection_events
from flaregen.render import PointLight, render_scene
from flaregen.render.reflectance import SAMPLES, reflectance_tables
from flaregen.render.spectrum import channel_weights, rgb_to_spectra
from flaregen.render.stages.optics import with_coating

from .reference import front_aperture_rays, macleod

GHOSTS = ((2, 0), (6, 3), (9, 7))
WAVELENGTHS = np.array([450.0, 550.0, 650.0])


@pytest.fixture(scope="module")
def coated(double_gauss):
    return with_coating(double_gauss, "mixed")


def _reference(lens, ev, wl, cos_theta):
    """(Rs, Rp) of an event by the characteristic-matrix method (tests/reference.py): the
    coating faces the air; light from the glass meets its layers in reverse order."""
    n_in, n_out = float(ev.medium_in.index(wl)), float(ev.medium_out.index(wl))
    coating = lens.surfaces[ev.surface].coating
    layers = ()
    if coating is not None and np.isclose(min(n_in, n_out), 1.0):
        layers = ((coating.index, coating.design_wavelength_nm / (4 * coating.index)),)
    if n_in > n_out:
        layers = layers[::-1]
    theta = np.arccos(np.clip(cos_theta, 0.0, 1.0))
    rs, rp, _, _ = macleod(n_in, layers, n_out, wl, theta)
    return np.abs(rs) ** 2, np.abs(rp) ** 2


def test_tables_match_the_characteristic_matrix_and_the_normal_incidence_formula(coated):
    tables = reflectance_tables(coated, list(GHOSTS), WAVELENGTHS)
    cos = np.linspace(0.0, 1.0, SAMPLES)
    angles = np.cos(np.radians(np.arange(0.0, 80.01, 0.5)))
    for p, ghost in enumerate(GHOSTS):
        events = path_events(coated, ghost)
        for li, wl in enumerate(WAVELENGTHS):
            for m, e in enumerate(tables.events[p]):
                ev = events[e]
                row = tables.table[tables.rows[p][li][m]]
                rs, rp = _reference(coated, ev, wl, cos[1:])  # (singular at grazing)
                assert np.max(np.abs(row[0, 1:] - rs)) < 1e-9
                assert np.max(np.abs(row[1, 1:] - rp)) < 1e-9
                # at normal incidence: today's formula (s = p there)
                r0 = normal_reflectance(ev.medium_in.index(wl), ev.medium_out.index(wl),
                                        coated.surfaces[ev.surface].coating, wl)
                assert row[0, -1] == pytest.approx(float(r0), rel=1e-12, abs=1e-15)
                # linear interpolation between table samples, 0-80 degrees: within 1e-5
                # where R < 0.1, within 1 % on the steep rise to total internal reflection
                for pol in (0, 1):
                    exact = _reference(coated, ev, wl, angles)[pol]
                    err = np.abs(np.interp(angles, cos, row[pol]) - exact)
                    assert np.all(err <= np.where(exact < 0.1, 1e-5, 1e-2 * exact))
        # the rest of the path at normal incidence: with the reflections' R(1), today's product
        r1 = np.prod([tables.table[tables.rows[p][1][m], 0, -1]
                      for m in range(len(tables.events[p]))])
        assert tables.transmission[p][1] * r1 == pytest.approx(
            fg.path_transmission(coated, ghost, 550.0), rel=1e-12)


@pytest.mark.parametrize("ghost", [(2, 0), (10, 6)])
def test_kernel_incidence_cosines_match_the_exact_tracer(double_gauss, ghost):
    system = next(iter(lens_kernels(double_gauss, degree=5, wavelengths=[550.0],
                                    ghosts=[ghost], primary=False, incidence=True).values()))
    data = landing_samples(double_gauss, ghost, 550.0, 4000, seed=11)
    out = np.asarray(system.evaluate(data.inputs))
    position_err = np.max(np.hypot(*(out[:, :2] - data.exact[:, :2]).T))
    for e in reflection_events(double_gauss, ghost):
        col = system.outputs.index(f"cos{e}")
        err = np.max(np.abs(out[:, col] - data.cosines[:, e]))
        # a cosine error of the order of the sensor error over the lens's scale
        assert err < max(1e-4, 10 * position_err / abs(double_gauss.efl))


def _ghost_energy_reference(lens, ghost, wl, light, width, height, n=1_000_000):
    """Exact-tracer Monte Carlo of a ghost's power in the image, as a fraction of the power
    through the full aperture: rays over the whole front aperture, each weighted by its
    refractions at normal incidence and its reflections at its own angle (s and p products
    averaged)."""
    d = light.direction()
    rays, area = front_aperture_rays(lens, d, n, np.random.default_rng(5))
    res = fg.trace(lens, rays, wl, ghost=ghost, return_hits=True)
    pixel = lens.sensor.width_mm / width
    lands = res.valid & (np.abs(res.rays[:, 0]) <= width / 2 * pixel) & (
        np.abs(res.rays[:, 1]) <= height / 2 * pixel)
    events = path_events(lens, ghost)
    ts, tp = np.ones(lands.sum()), np.ones(lands.sum())
    refract = 1.0
    for k, ev in enumerate(events):
        if ev.medium_in == ev.medium_out:
            continue
        if ev.reflect:
            rs, rp = _reference(lens, ev, wl, res.cosines[k][lands])
            ts, tp = ts * rs, tp * rp
        else:
            refract *= 1.0 - float(normal_reflectance(ev.medium_in.index(wl),
                                                      ev.medium_out.index(wl),
                                                      lens.surfaces[ev.surface].coating, wl))
    full = np.pi * lens.entrance_radius**2  # the lens file's aperture (with_fstop keeps it)
    return refract * 0.5 * (ts + tp).sum() / n * area / full, d[2]


@pytest.mark.parametrize("method", ["raster", "splat"])
def test_rendered_ghost_energy_weights_each_ray_by_its_angle(coated, method):
    ghost, wl, light = (4, 2), 550.0, PointLight(9.0, 5.0, 3.0)
    options = {"width": 320, "height": 180, "wavelengths": 1, "ghosts_only": True,
               "ghosts": (ghost,), "degree": 5, "lambert": False, "gamut_fix": False,
               "fstop": 4.0, "blades": 0}
    lens = with_fstop(coated, 4.0)
    image = render_scene(coated, light, method=method, samples=2_000_000,
                         **options).image.sum()
    normal = render_scene(coated, light, method=method, samples=2_000_000, fresnel="normal",
                          **options).image.sum()
    power, cos_in = _ghost_energy_reference(lens, ghost, wl, light, 320, 180)
    weights = channel_weights([wl])
    spectrum = rgb_to_spectra([[light.intensity] * 3], weights)[0, 0]
    expected = spectrum * weights[0].sum() * cos_in * power
    assert image == pytest.approx(expected, rel=0.01)
    # and it differs measurably from normal incidence at this angle
    assert abs(image / normal - 1.0) > 0.05


def test_lens_files_give_film_stacks_per_surface(tmp_path, double_gauss):
    from flaregen.lens.formats.writer import lens_to_spec, spec_to_toml

    spec = lens_to_spec(double_gauss)
    stack = [[1.38, 99.6], [2.05, 134.1], [1.63, 84.4]]
    spec["surfaces"][0]["coating"] = {"layers": stack}
    spec["surfaces"][1]["coating"] = {"n": 1.38, "thickness": 99.6}
    path = tmp_path / "stacked.toml"
    path.write_text(spec_to_toml(spec))
    lens = fg.load_lens(path)
    # written back and read again: the same stacks
    again = tmp_path / "again.toml"
    again.write_text(spec_to_toml(lens_to_spec(lens)))
    assert fg.load_lens(again).surfaces[0].coating == lens.surfaces[0].coating
    # the front surface's reflectance at normal incidence, by the characteristic matrix
    ev = path_events(lens, (1, 0))[0]
    n_glass = float(ev.medium_out.index(550.0))
    rs, _, _, _ = macleod(1.0, [tuple(x) for x in stack], n_glass, 550.0, np.array([0.0]))
    r = normal_reflectance(1.0, n_glass, lens.surfaces[0].coating, 550.0)
    assert float(r) == pytest.approx(float(np.abs(rs[0]) ** 2), rel=1e-9)
    tables = reflectance_tables(lens, [(1, 0)], [550.0])
    assert tables.table[tables.rows[0][0][1], 0, -1] == pytest.approx(float(r), rel=1e-12)


@pytest.mark.parametrize("coating", [{"layers": []}, {"layers": [[1.38]]},
                                     {"n": 1.38, "thickness": -5}, {"layers": [["x", 9]]}])
def test_bad_film_stacks_are_refused_with_the_field(tmp_path, double_gauss, coating):
    from flaregen.errors import LensSpecError
    from flaregen.lens.formats.writer import lens_to_spec, spec_to_toml

    spec = lens_to_spec(double_gauss)
    spec["surfaces"][2]["coating"] = coating
    path = tmp_path / "bad.toml"
    path.write_text(spec_to_toml(spec))
    with pytest.raises(LensSpecError, match="coating") as info:
        fg.load_lens(path)
    assert "bad.toml" in str(info.value) and "surface" in str(info.value)
