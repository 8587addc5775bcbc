"""Lens input hardening: clean errors for malformed input, physics checks for impossible
lenses, and the lenient mode. One regression test per case found by the adversarial review."""

from __future__ import annotations

import math
import os
import sys
import threading
import warnings

import numpy as np
import pytest

import flaregen as fg
from flaregen.errors import GlassError, LensSpecError
from flaregen.lens import Surface, lens_from_dict
from flaregen.lens.formats.files import MAX_FILE_BYTES
from flaregen.lens.glass import AIR
from flaregen.lens.validate import LensWarning, edge_gap, sag

from .conftest import DATA

LIBRARY = ["doublet", "double-gauss", "cooke-triplet", "tessar"]


def _spec(front=None, back=None, **top):
    """A biconvex N-BK7 singlet; ``front``/``back`` update its two surfaces."""
    surfaces = [
        {"radius": 50.0, "thickness": 5.0, "medium": "N-BK7", "semi_aperture": 10.0},
        {"radius": -50.0, "thickness": 40.0, "medium": "air", "semi_aperture": 10.0},
    ]
    surfaces[0].update(front or {})
    surfaces[1].update(back or {})
    return {"name": "test", "surfaces": surfaces, **top}


def _fails(exc_type, spec, *fragments, lenient=False):
    with pytest.raises(exc_type) as info:
        lens_from_dict(spec, "my.toml", lenient=lenient)
    message = str(info.value)
    assert "my.toml" in message and "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    return message


# --- 1. tracebacks become clean errors ---------------------------------------------------

@pytest.mark.parametrize("coating,fragments", [
    ({"n": "x"}, ["field 'coating'", "'n'", "'x'", "not a number"]),
    ({"n": [1]}, ["field 'coating'", "'n'", "[1]"]),
    ({"n": True}, ["'n'", "True"]),
    ({"wavelength": "550"}, ["'wavelength'", "'550'"]),
    ({"n": math.nan}, ["'n'", "nan", "finite"]),
    ({"n": 10**400}, ["'n'", "too large"]),
    ({"n": 4.0}, ["coating index n = 4.0", "1 < n < 3"]),
])
def test_bad_coating_values_name_field_and_value(coating, fragments):
    _fails(LensSpecError, _spec(back={"coating": coating}),
           "surfaces[1] (surface 2)", *fragments)
    _fails(LensSpecError, _spec(coating=coating), "field 'coating'", *fragments)


@pytest.mark.parametrize("front,fragments", [
    ({"radius": True}, ["field 'radius'", "True", "not a number"]),
    ({"thickness": 10**400}, ["field 'thickness'", "too large"]),
    ({"thickness": 1e30}, ["field 'thickness'", "1e+30", "1e+06"]),
    ({"thickness": "nan"}, ["field 'thickness'", "'nan'"]),
    ({"semi_aperture": math.inf}, ["field 'semi_aperture'", "inf", "finite"]),
    ({"semi_aperture": [[[[[[1]]]]]]}, ["field 'semi_aperture'", "not a number"]),
    ({"stop": [[[[[[1]]]]]]}, ["field 'stop'", "true or false"]),
    ({"medium": {"nd": True, "vd": 50.0}}, ["field 'medium'", "nd=True"]),
    ({"medium": {"nd": 10**400, "vd": 50.0}}, ["field 'medium'", "finite"]),
    ({"medium": {"nd": 1.5, "vd": 50.0, "name": [[1]]}}, ["field 'medium'", "[[1]]"]),
    ({"medium": {1: 2}}, ["field 'medium'", "nd and vd"]),
    ({"medium": "x" * 10000}, ["field 'medium'", "unknown glass"]),
])
def test_wrong_types_and_extreme_numbers_name_field_and_value(front, fragments):
    message = _fails(ValueError, _spec(front=front), "surfaces[0] (surface 1)", *fragments)
    assert len(message) < 1000


def test_non_string_name_and_bad_resolution():
    _fails(LensSpecError, _spec(name=[[[[1]]]]), "field 'name'", "must be a string")
    _fails(LensSpecError, _spec(sensor={"resolution": [10**30, 2]}), "'resolution'", "1-65536")
    _fails(LensSpecError, _spec(**{"surfaces": [{}] * 600}), "600 surfaces", "at most 500")


def test_integers_beyond_python_digit_limit(tmp_path):
    _fails(LensSpecError, _spec(front={"radius": 10**5000}), "field 'radius'",
           "an integer of 16610 bits", "too large")
    _fails(GlassError, _spec(front={"medium": {"nd": 10**5000, "vd": 50}}), "nd=an integer")
    _fails(LensSpecError, _spec(back={"colour": 1, 7: 2}), "unknown key(s) 7, colour")
    path = tmp_path / "digits.toml"
    path.write_text("name = 1" + "0" * 5000 + "\n")
    with pytest.raises(LensSpecError, match=r"digits\.toml: not valid TOML"):
        fg.load_lens(path)


def test_deeply_nested_toml_is_a_clean_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("name = " + "[" * 2000 + "]" * 2000 + "\n")
    with pytest.raises(LensSpecError, match=r"deep\.toml: not valid TOML: .*nested too deeply"):
        fg.load_lens(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_is_refused_without_blocking(tmp_path):
    path = tmp_path / "x.toml"
    os.mkfifo(path)
    outcome = []

    def load():
        try:
            fg.load_lens(path)
        except LensSpecError as exc:
            outcome.append(str(exc))

    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(10.0)
    if worker.is_alive():  # unblock the reader before failing
        with open(os.open(path, os.O_WRONLY | os.O_NONBLOCK), "w"):
            pass
        pytest.fail("load_lens blocked on a FIFO")
    assert outcome and "x.toml" in outcome[0] and "not a regular file" in outcome[0]


def test_directory_and_device_are_refused(tmp_path):
    folder = tmp_path / "x.toml"
    folder.mkdir()
    with pytest.raises(LensSpecError, match=r"x\.toml: not a regular file"):
        fg.load_lens(folder)
    if sys.platform.startswith("linux"):
        with pytest.raises(LensSpecError, match=r"/dev/zero: not a regular file"):
            fg.load_lens("/dev/zero")


def test_file_size_is_capped(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "wb") as handle:
        handle.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(LensSpecError, match=rf"big\.toml: {MAX_FILE_BYTES + 1} bytes; .*at most"):
        fg.load_lens(path)


def test_non_utf8_and_nul_in_name(tmp_path):
    path = tmp_path / "latin.toml"
    path.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(LensSpecError, match=r"latin\.toml: not UTF-8 text"):
        fg.load_lens(path)
    with pytest.raises(LensSpecError, match="cannot read"):
        fg.load_lens("bad\0name.toml")


# --- 2. physically impossible lenses ------------------------------------------------------

def test_sag_formula():
    assert sag(50.0, 10.0) == pytest.approx(50.0 - math.sqrt(2400.0), rel=1e-14)
    assert sag(-50.0, 10.0) == pytest.approx(-(50.0 - math.sqrt(2400.0)), rel=1e-14)
    assert sag(math.inf, 10.0) == 0.0 and sag(5.0, 5.0) == 5.0
    assert sag(1e300, 1.0) == pytest.approx(0.5e-300)


@pytest.mark.parametrize("seed", range(3))
def test_three_heights_find_every_crossing(seed):
    """The gap between two caps is monotonic in h, so h = 0 and the two semi-apertures
    decide; checked against a dense scan over random pairs."""
    rng = np.random.default_rng(seed)
    for _ in range(150):
        radii = rng.choice([-1.0, 1.0], 2) * rng.uniform(2.0, 60.0, 2)
        sas = rng.uniform(0.1, 1.0, 2) * np.abs(radii)
        pair = [Surface(radius=float(r), thickness=float(rng.uniform(0.0, 5.0)), medium=AIR,
                        semi_aperture=float(h)) for r, h in zip(radii, sas, strict=True)]
        heights = np.append(np.linspace(0.0, max(sas), 801), sas)
        dense = min(edge_gap(*pair, float(h)) for h in heights)
        three = min(edge_gap(*pair, h) for h in (0.0, *sas))
        assert three == pytest.approx(dense, abs=1e-9)


def test_overlapping_surfaces_are_refused():
    # overlap.toml of the review: 1 mm of glass between two R = 20 caps of 15 mm
    spec = _spec(front={"radius": 20.0, "thickness": 1.0, "semi_aperture": 15.0},
                 back={"radius": -20.0, "semi_aperture": 15.0})
    gap = 1.0 - 2.0 * (20.0 - math.sqrt(400.0 - 225.0))
    _fails(LensSpecError, spec, "surfaces[0] (surface 1) and surfaces[1] (surface 2)",
           "overlap", "height 15 mm", f"{gap:.6g} mm")


def test_crossing_beyond_the_smaller_aperture_is_refused():
    # a wide convex front whose rim passes the flat land of a narrow back surface
    spec = _spec(front={"radius": 30.0, "thickness": 3.0, "semi_aperture": 20.0},
                 back={"radius": math.inf, "semi_aperture": 5.0})
    _fails(LensSpecError, spec, "surfaces[0] (surface 1) and surfaces[1] (surface 2)",
           "height 20 mm", "semi-apertures 20 and 5 mm")


def test_air_gap_overlap_names_the_surfaces():
    spec = _spec()
    spec["surfaces"][1]["thickness"] = 0.5
    spec["surfaces"].append({"radius": -15.0, "thickness": 3.0, "medium": "N-BK7",
                             "semi_aperture": 10.0})
    spec["surfaces"].append({"radius": -40.0, "thickness": 40.0, "medium": "air",
                             "semi_aperture": 10.0})
    _fails(LensSpecError, spec, "surfaces[1] (surface 2) and surfaces[2] (surface 3)")


def test_zero_thickness_glass_is_refused():
    _fails(LensSpecError, _spec(front={"thickness": 0.0}), "surfaces[0] (surface 1)",
           "'thickness'", "'N-BK7'", "0 mm", "> 0 mm")


def test_zero_air_gap_between_cemented_equal_radii_is_accepted():
    spec = _spec()
    spec["surfaces"][1]["thickness"] = 0.0
    spec["surfaces"].append({"radius": -50.0, "thickness": 3.0, "medium": "N-SF10",
                             "semi_aperture": 10.0})
    spec["surfaces"].append({"radius": -200.0, "thickness": 40.0, "medium": "air",
                             "semi_aperture": 10.0})
    assert len(lens_from_dict(spec).surfaces) == 4


def test_wild_dispersion_is_refused():
    _fails(GlassError, _spec(front={"medium": {"nd": 3.0, "vd": 5.0}}),
           "surfaces[0] (surface 1) field 'medium'", "at 440 nm", "1-3", "440-660 nm")


def test_huge_thickness_field_is_refused_and_derived_field_is_capped():
    _fails(LensSpecError, _spec(front={"thickness": 1e30}), "'thickness'", "1e+30")
    # a 1.5 mm focal length on a 36 mm sensor: a derived field of 85.7 deg
    spec = _spec(front={"radius": 1.5, "semi_aperture": 1.0, "thickness": 1.0},
                 back={"radius": -1.5, "semi_aperture": 1.0})
    _fails(LensSpecError, spec, "field 'field_angle'", "deg", "< 85 deg", "sensor half-diagonal",
           "EFL")


def test_tiny_lengths_and_fields_are_refused():
    _fails(LensSpecError, _spec(sensor={"width": 1e-300}), "sensor field 'width'", "1e-300",
           "1e-06 mm")
    _fails(LensSpecError, _spec(entrance_radius=1e-9), "field 'entrance_radius'", "1e-09")
    _fails(LensSpecError, _spec(field_angle=1e-9), "field 'field_angle'", "1e-09 deg",
           "0.001 <= field < 60 deg", "given by field_angle")
    _fails(LensSpecError, _spec(field_angle=60.0), "field 'field_angle'", "60.0 deg")
    _fails(LensSpecError, _spec(sensor={"width": 1e-5}), "0.001 <= field < 85 deg",
           "derived from the sensor half-diagonal")


def test_sensor_behind_the_last_vertex_and_afocal_lens():
    _fails(LensSpecError, _spec(sensor={"distance": -1.0}), "sensor field 'distance'", "-1.0")
    # a last surface convex towards the sensor, whose rim reaches past a sensor 0.5 mm behind
    spec = _spec(front={"radius": -50.0}, back={"radius": 30.0}, sensor={"distance": 0.5})
    rim = 5.0 + 30.0 - math.sqrt(800.0)
    _fails(LensSpecError, spec, "sensor plane z = 5.5 mm", f"rim of its surface (z = {rim:.6g}")
    spec = _spec(front={"radius": math.inf}, back={"radius": math.inf})
    _fails(LensSpecError, spec, "paraxial image")


@pytest.mark.parametrize("line,fragments", [
    ("100 10 abbe 1.5 -40 20", ["line 1", "abbe -40", "0 (no dispersion) or 5-120"]),
    ("100 10 abbe 1.5 200 20", ["line 1", "abbe 200"]),
    ("100 10 abbe 3.5 50 20", ["line 1", "ior 3.5", "1-3"]),
])
def test_fx_accepts_the_toml_ranges(tmp_path, line, fragments):
    path = tmp_path / "bad.fx"
    path.write_text(line + "\n-100 80 air 20\n")
    with pytest.raises(LensSpecError) as info:
        fg.load_lens(path)
    for fragment in ["bad.fx", *fragments]:
        assert fragment in str(info.value)


def test_fx_abbe_zero_means_no_dispersion(tmp_path):
    path = tmp_path / "flat.fx"
    path.write_text("100 10 abbe 1.5 0 20\n-100 80 air 20\n")
    lens = fg.load_lens(path)
    assert lens.surfaces[0].medium.index(450.0) == lens.surfaces[0].medium.index(650.0) == 1.5


@pytest.mark.parametrize("scale,fragment", [("1e307", "not a finite number"),
                                            ("1e300", "larger than the accepted 1e\\+06 mm"),
                                            ("0", "must be > 0"), ("-2", "must be > 0")])
def test_fx_scale_must_be_positive_and_keep_lengths_finite(tmp_path, scale, fragment):
    path = tmp_path / "scaled.fx"
    path.write_text(f"#!scale {scale}\n100 10 abbe 1.5 60 20\n-100 80 air 20\n")
    with pytest.raises(LensSpecError, match=rf"scaled\.fx: .*{fragment}"):
        fg.load_lens(path)


# --- 3. lenient mode ----------------------------------------------------------------------

def test_lenient_clamps_semi_aperture_to_radius():
    # as in a public 18-lens patent set: semi-aperture 0.82 mm on a 0.8146 mm radius
    spec = _spec(front={"radius": 0.8146, "thickness": 0.9, "semi_aperture": 0.82},
                 back={"radius": -5.0, "semi_aperture": 0.7, "thickness": 2.0},
                 sensor={"width": 2.0})
    _fails(LensSpecError, spec, "surfaces[0] (surface 1) field 'semi_aperture'", "0.82")
    with pytest.warns(LensWarning, match=r"surfaces\[0\] \(surface 1\) field 'semi_aperture': "
                                         r"0\.82 mm .* clamped it to 0\.8146 mm"):
        lens = lens_from_dict(spec, "my.toml", lenient=True)
    assert lens.surfaces[0].semi_aperture == 0.8146


def test_lenient_shrinks_semi_apertures_to_zero_edge_thickness():
    # edge thickness 2 - 2 (20 - sqrt(400 - 6.5^2)) = -0.171 mm; zero at h = sqrt(39)
    spec = _spec(front={"radius": 20.0, "thickness": 2.0, "semi_aperture": 6.5},
                 back={"radius": -20.0, "semi_aperture": 6.5})
    with pytest.warns(LensWarning) as record:
        lens = lens_from_dict(spec, "my.toml", lenient=True)
    messages = [str(w.message) for w in record]
    assert len(messages) == 2
    for k, message in enumerate(messages):
        assert message.startswith(f"my.toml: surfaces[{k}] (surface {k + 1}) field "
                                  "'semi_aperture': the edge thickness between surfaces[0]")
        assert "-0.1714 mm at height 6.5 mm" in message and "from 6.5 to 6.245 mm" in message
    front, back = lens.surfaces
    assert front.semi_aperture == back.semi_aperture == pytest.approx(math.sqrt(39.0))
    assert edge_gap(front, back, front.semi_aperture) == pytest.approx(0.0, abs=1e-9)
    # the lenient result is a lens that strict mode accepts
    strict = _spec(front={"radius": 20.0, "thickness": 2.0,
                          "semi_aperture": front.semi_aperture},
                   back={"radius": -20.0, "semi_aperture": back.semi_aperture})
    assert lens_from_dict(strict).surfaces == lens.surfaces


def test_lenient_shrinks_the_wider_surface_in_a_second_step():
    # the narrow front shrinks first; then the wider back crosses its flat land and shrinks
    spec = _spec(front={"radius": 20.0, "thickness": 2.0, "semi_aperture": 6.5},
                 back={"radius": -20.0, "semi_aperture": 8.0})
    with pytest.warns(LensWarning) as record:
        lens = lens_from_dict(spec, "my.toml", lenient=True)
    assert [str(w.message).split(" field")[0] for w in record] == [
        "my.toml: surfaces[0] (surface 1)", "my.toml: surfaces[1] (surface 2)"]
    assert "from 8 to 6.245 mm" in str(record[1].message)
    front, back = lens.surfaces
    assert min(edge_gap(front, back, h) for h in np.linspace(0.0, 8.0, 81)) >= 0.0


def test_lenient_refuses_large_fixes_and_does_not_clamp_other_errors():
    spec = _spec(front={"radius": 20.0, "thickness": 1.0, "semi_aperture": 15.0},
                 back={"radius": -20.0, "semi_aperture": 15.0})
    _fails(LensSpecError, spec, "more than lenient mode's 25% reduction", lenient=True)
    _fails(LensSpecError, _spec(front={"thickness": 0.0}), "centre thickness", lenient=True)
    _fails(LensSpecError, _spec(front={"semi_aperture": 100.0}), "'semi_aperture'", lenient=True)


def test_load_lens_lenient(tmp_path):
    path = tmp_path / "patent.toml"
    path.write_text('[[surfaces]]\nradius = 0.8146\nthickness = 0.9\nmedium = "N-BK7"\n'
                    'semi_aperture = 0.82\n[[surfaces]]\nradius = -5.0\nthickness = 2.0\n'
                    'medium = "air"\nsemi_aperture = 0.7\n[sensor]\nwidth = 2.0\n')
    with pytest.raises(LensSpecError, match=r"patent\.toml"):
        fg.load_lens(path)
    with pytest.warns(LensWarning, match=r"patent\.toml"):
        assert fg.load_lens(path, lenient=True).surfaces[0].semi_aperture == 0.8146


# --- no behaviour change for valid lenses -------------------------------------------------

@pytest.mark.parametrize("name", [*LIBRARY, str(DATA / "doublet.fx"),
                                  str(DATA / "usp3376090-double-gauss.fx")])
def test_valid_lenses_load_unchanged_and_without_lens_warnings(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("error", LensWarning)
        strict = fg.load_lens(name)
        assert fg.load_lens(name, lenient=True) == strict
    for front, back in zip(strict.surfaces, strict.surfaces[1:], strict=False):
        assert edge_gap(front, back, min(front.semi_aperture, back.semi_aperture)) > 0.0
