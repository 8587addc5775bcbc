"""Lens model, glass dispersion and paraxial figures against independent published values."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import flaregen as fg
from flaregen.errors import GlassError, LensSpecError
from flaregen.lens.formats.fx import FxWarning
from flaregen.lens.paraxial import efl_and_bfl

from .conftest import DATA


def _efl_bfl(lens, wl):
    return efl_and_bfl([s.curvature for s in lens.surfaces],
                       [s.thickness for s in lens.surfaces], lens.indices(wl))


# Figures from shared/reference/lenses.md (an independent real-ray optical design program).
def test_doublet_sensor_plane(doublet):
    assert doublet.sensor_z == pytest.approx(124.7474, abs=1e-3)
    efl, bfl = _efl_bfl(doublet, 550.0)
    assert efl == pytest.approx(119.972, abs=2e-3)
    assert bfl == pytest.approx(110.9474, abs=1e-3)
    assert _efl_bfl(doublet, 587.56)[0] == pytest.approx(120.014, abs=2e-3)


def test_double_gauss_focal_length(double_gauss):
    assert _efl_bfl(double_gauss, 587.56)[0] == pytest.approx(100.004, abs=2e-3)
    assert _efl_bfl(double_gauss, 550.0)[0] == pytest.approx(99.982, abs=2e-3)
    assert double_gauss.stop_index == 5
    # paraxial image 61.490 behind surface 11 at the d line
    assert _efl_bfl(double_gauss, 587.56)[1] == pytest.approx(61.490, abs=2e-3)


@pytest.mark.parametrize("name,efl,bfl", [("tessar", 99.996, 79.809),
                                          ("cooke-triplet", 50.000, None)])
def test_other_bundled_focal_lengths(name, efl, bfl):
    lens = fg.load_lens(name)
    got_efl, got_bfl = _efl_bfl(lens, 587.56)
    assert got_efl == pytest.approx(efl, abs=2e-3)
    if bfl is not None:
        assert got_bfl == pytest.approx(bfl, abs=2e-3)


@pytest.mark.parametrize("glass,values", [
    ("N-SSK8", (1.624884, 1.620368, 1.616962)),
    ("N-SF10", (1.743151, 1.733662, 1.726737)),
])
def test_sellmeier_check_values(glass, values):
    got = fg.glass_index(glass, [500.0, 550.0, 600.0])
    np.testing.assert_allclose(got, values, atol=2e-6)


def test_catalogue_reproduces_published_nd_vd():
    from flaregen.lens.glass import catalogue
    for g in catalogue().values():
        nd, nf, nc = g.index(np.array([587.5618, 486.1327, 656.2725]))
        assert nd == pytest.approx(g.nd, abs=3e-5), g.name
        assert (nd - 1) / (nf - nc) == pytest.approx(g.vd, abs=0.06), g.name


def test_cauchy_from_nd_vd_reproduces_nd_and_abbe_number():
    spec = {"nd": 1.6398, "vd": 34.6}
    nd, nf, nc = fg.glass_index(spec, [587.561, 486.1, 656.3])
    assert nd == pytest.approx(1.6398, abs=1e-9)
    assert (nd - 1) / (nf - nc) == pytest.approx(34.6, rel=1e-6)


def test_unknown_glass_names_closest():
    with pytest.raises(GlassError, match="N-SSK8") as info:
        fg.glass_index("N-SSK9", 550.0)
    assert isinstance(info.value, ValueError)


def test_lens_is_immutable(doublet):
    with pytest.raises(AttributeError):
        doublet.sensor_z = 3.0
    with pytest.raises(AttributeError):
        doublet.surfaces[0].radius = 3.0


def _spec(**surface_changes):
    surfaces = [
        {"radius": 50.0, "thickness": 5.0, "medium": "N-BK7", "semi_aperture": 10.0},
        {"radius": -50.0, "thickness": 40.0, "medium": "air", "semi_aperture": 10.0},
    ]
    surfaces[1].update(surface_changes)
    return {"name": "test", "surfaces": surfaces}


@pytest.mark.parametrize("changes,fragment", [
    ({"thickness": -1.0}, "surfaces[1] (surface 2) field 'thickness'"),
    ({"medium": "unobtainium"}, "surfaces[1] (surface 2) field 'medium'"),
    ({"semi_aperture": 60.0}, "larger than |radius|"),
    ({"radius": "round"}, "field 'radius'"),
    ({"colour": "red"}, "unknown key(s) colour"),
    ({"stop": "yes"}, "field 'stop'"),
])
def test_bad_specs_name_surface_and_field(changes, fragment):
    with pytest.raises(ValueError) as info:
        fg.lens.lens_from_dict(_spec(**changes), "my.toml")
    assert isinstance(info.value, LensSpecError | GlassError)
    assert "my.toml" in str(info.value) and fragment in str(info.value)


def test_flat_surfaces_as_inf_or_zero():
    spec = _spec()
    spec["surfaces"][0]["radius"] = 0
    a = fg.lens.lens_from_dict(spec)
    spec["surfaces"][0]["radius"] = math.inf
    b = fg.lens.lens_from_dict(spec)
    assert a.surfaces[0].curvature == b.surfaces[0].curvature == 0.0
    assert a.sensor_z == b.sensor_z


def test_sensor_distance_overrides_paraxial_focus():
    spec = _spec()
    spec["sensor"] = {"width": 24.0, "resolution": [600, 400], "distance": 30.0}
    lens = fg.lens.lens_from_dict(spec)
    assert lens.sensor_z == pytest.approx(35.0)
    assert lens.sensor.height_mm == pytest.approx(16.0)


def test_finite_object_distance_moves_focus_by_newton_equation():
    # Newton: x x' = -f^2 for a thin-ish lens; check against the paraxial image equation
    spec = _spec()
    inf_lens = fg.lens.lens_from_dict(spec)
    spec["object_distance"] = 1000.0
    near = fg.lens.lens_from_dict(spec)
    assert near.sensor_z > inf_lens.sensor_z
    # an axial point at 1 m images onto near.sensor_z: trace a paraxial ray from it
    u = 1e-6
    ray = np.array([[1000.0 * u, 0.0, u, 0.0]])
    out = fg.trace(near, ray).rays[0]
    assert abs(out[0]) < 1e-9


def test_fx_reads_hanika_double_gauss():
    lens = fg.load_lens(DATA / "usp3376090-double-gauss.fx")
    assert len(lens.surfaces) == 10
    assert lens.stop_index == 4 and lens.surfaces[4].medium.is_air
    assert lens.surfaces[0].medium.index(587.561) == pytest.approx(1.62, abs=1e-9)
    assert lens.surfaces[4].semi_aperture == 12.0
    assert math.isinf(lens.surfaces[4].radius)


def test_fx_matches_toml_and_warns_about_unsupported_directives(doublet):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lens = fg.load_lens(str(DATA / "doublet.fx"))
    assert any(issubclass(w.category, FxWarning) and "aspheric" in str(w.message)
               for w in caught)
    # names that match the catalogue (and its nd) use the Sellmeier data
    assert lens.surfaces[0].medium == doublet.surfaces[0].medium
    assert lens.sensor_z == pytest.approx(doublet.sensor_z, abs=1e-9)


def test_fx_scale_directive(tmp_path):
    text = "#!scale 0.5\n100 10 abbe 1.5 60 20\n-100 80 air 20\n"
    path = tmp_path / "half.fx"
    path.write_text(text)
    lens = fg.load_lens(path)
    assert lens.surfaces[0].radius == 50.0 and lens.surfaces[0].semi_aperture == 10.0
    assert lens.surfaces[0].thickness == 5.0


def test_fx_bad_line_names_file_and_line(tmp_path):
    path = tmp_path / "bad.fx"
    path.write_text("100 10 abbe 1.5 sixty 20\n")
    with pytest.raises(LensSpecError, match=r"bad.fx: line 1: abbe 'sixty'"):
        fg.load_lens(path)


def test_missing_file_and_malformed_toml(tmp_path):
    with pytest.raises(LensSpecError, match="no such file"):
        fg.load_lens(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[surfaces]\nradius = 3")
    with pytest.raises(LensSpecError, match=r"bad\.toml: not valid TOML"):
        fg.load_lens(bad)
