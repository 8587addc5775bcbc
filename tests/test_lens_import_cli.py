"""Real lenses in through the command line: .zmx files load and convert, lens databases list
and load by name, the f-number is reported and set."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import flaregen as fg
from flaregen.cli import main
from flaregen.lens import Sensor
from flaregen.lens.adjust import f_number, with_fstop
from flaregen.render import PointLight, render_scene

DATA = Path(__file__).parent / "data"


def test_zmx_loads_everywhere_and_converts_to_the_same_lens(tmp_path, capsys):
    zmx = DATA / "zmx" / "doublet-pickup.zmx"
    direct = fg.load_lens(str(zmx))
    out = tmp_path / "lens.toml"
    assert main(["convert", str(zmx), "-o", str(out)]) == 0
    converted = fg.load_lens(str(out))
    assert [s.radius for s in converted.surfaces] == [s.radius for s in direct.surfaces]
    assert converted.efl == pytest.approx(direct.efl, abs=1e-9)
    assert "wrote" in capsys.readouterr().out


def test_lens_database_lists_and_loads_by_name(capsys):
    db = DATA / "lensdb" / "three-lenses.json"
    assert main(["lenses", "--db", str(db)]) == 0
    text = capsys.readouterr().out
    assert "2 of 3 lenses load" in text and "refused" in text
    lens = fg.load_lens(f"{db}#1958-zeiss-tessar")
    assert len(lens.surfaces) > 3
    with pytest.raises(fg.errors.LensSpecError, match="name one as"):
        fg.load_lens(str(db))


def test_fstop_doubles_the_f_number_and_quarters_the_ghost_energy(doublet):
    own = f_number(doublet)
    slow = with_fstop(doublet, 2 * own)
    assert f_number(slow) == pytest.approx(2 * own, rel=1e-9)
    # a sensor wide enough to hold the whole (very defocused) ghost
    wide = dataclasses.replace(doublet, sensor=Sensor(width_mm=600.0, width_px=600,
                                                      height_px=400))
    # (normal-incidence coatings: at their angles the outer rays reflect differently)
    options = {"wavelengths": 1, "ghosts_only": True, "ghosts": ((2, 0),), "lambert": False,
               "gamut_fix": False, "fresnel": "normal"}
    light = PointLight(1.0, 0.5)
    full = render_scene(wide, light, **options).image
    half = render_scene(wide, light, fstop=2 * own, **options).image
    assert half.sum() / full.sum() == pytest.approx(0.25, rel=0.01)
    # a defocused ghost gets smaller, not dimmer: its irradiance at the centre stays
    centre = (slice(190, 210), slice(290, 310))
    assert half[centre].mean() == pytest.approx(full[centre].mean(), rel=0.05)


def test_info_prints_the_f_number(capsys):
    assert main(["info", "double-gauss"]) == 0
    assert "f-number f/2.01" in capsys.readouterr().out


def test_focus_puts_the_sensor_where_rays_from_the_object_point_meet(doublet):
    from flaregen.lens.adjust import with_focus

    near = with_focus(doublet, 1000.0)
    assert near.sensor_z > doublet.sensor_z  # a near object images farther back
    # paraxial rays from the axial object point 1000 mm in front meet on the new sensor
    h = [0.2, 0.5, 1.0]
    rays = [[y, 0.0, y / (1000.0**2 + y * y) ** 0.5, 0.0] for y in h]
    hits = fg.trace(near, rays, 550.0).rays[:, 0]
    assert abs(hits).max() < 2e-3  # mm, against 0.1-0.5 mm on the infinity-focus plane
    far = fg.trace(doublet, rays, 550.0).rays[:, 0]
    assert abs(far).max() > 0.05
    with pytest.raises(fg.errors.OptionError, match="no real image"):
        with_focus(doublet, 50.0)
