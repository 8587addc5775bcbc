"""The lentil-style JSON lens database reader: good lenses load, a bad one is reported."""

from __future__ import annotations

import json
import math

import pytest

from flaregen.cli import main
from flaregen.errors import LensSpecError
from flaregen.lens.formats.lensdb import LensDbEntry, LensDbWarning, read_lensdb
from flaregen.lens.glass import CauchyGlass, catalogue
from flaregen.lens.spec import lens_from_dict

from .conftest import DATA

DB = DATA / "lensdb" / "three-lenses.json"


def test_three_lenses_give_two_specs_and_one_error():
    entries = read_lensdb(DB)
    assert [e.name for e in entries] == ["2010-edmund-achromat", "1958-zeiss-tessar",
                                         "1900-unknown-broken-singlet"]
    good = [e for e in entries if e.spec is not None]
    bad = [e for e in entries if e.error is not None]
    assert len(good) == 2 and len(bad) == 1
    assert bad[0].spec is None
    assert "three-lenses.json lens 3 (1900-unknown-broken-singlet): element 1: missing " \
           "field 'housing-radius'" in bad[0].error
    name, spec, error = good[0]  # an entry unpacks as (name, spec, error)
    assert (name, error) == ("2010-edmund-achromat", None) and spec["surfaces"]
    assert isinstance(entries[0], LensDbEntry)


def test_achromat_uses_catalogue_glasses_and_matches_the_reference():
    achromat = lens_from_dict(read_lensdb(DB)[0].spec, "achromat")
    assert achromat.surfaces[0].medium is catalogue()["N-SSK8"]  # n_d 1.61773 matches
    assert achromat.surfaces[1].medium is catalogue()["N-SF10"]
    assert achromat.efl == pytest.approx(119.972, abs=2e-3)  # shared/reference/lenses.md


def test_tessar_iris_is_a_flat_stop_in_air_and_glasses_use_nd_vd():
    tessar = lens_from_dict(read_lensdb(DB)[1].spec, "tessar")
    assert tessar.stop_index == 3
    stop = tessar.surfaces[3]
    assert math.isinf(stop.radius) and stop.medium.is_air and stop.semi_aperture == 15.0
    first = tessar.surfaces[0].medium
    assert isinstance(first, CauchyGlass) and (first.nd, first.vd) == (1.691, 54.8)
    assert tessar.efl == pytest.approx(99.93096380001114, abs=1e-9)  # the bundled tessar


def _db(**element_changes) -> str:
    data = json.loads(DB.read_text("utf-8"))
    lens = data["1"]
    lens["optical-elements-patent"][0].update(element_changes)
    return json.dumps({"1": lens})


def test_aspheric_element_is_reported_not_raised():
    (entry,) = read_lensdb(_db(**{"aspherical-equation": [0.0, 1e-6, 0.0, 0.0]}))
    assert entry.spec is None and "element 0: lens-geometry" in entry.error


def test_zoom_thickness_uses_the_first_value():
    with pytest.warns(LensDbWarning, match="zoom thicknesses"):
        (entry,) = read_lensdb(_db(thickness=[9.6, 12.0, 15.0]))
    assert entry.spec["surfaces"][0]["thickness"] == 9.6


def test_focal_length_scaling():
    (entry,) = read_lensdb(_db(), focal_length=60.0)  # 120 mm patent focal length
    assert entry.spec["surfaces"][0]["radius"] == pytest.approx(65.22 / 2.0)
    assert entry.spec["surfaces"][0]["semi_aperture"] == pytest.approx(10.0)


@pytest.mark.parametrize("text", ["[1, 2]", "{}", "{not json"])
def test_a_file_that_is_no_database_raises(text):
    with pytest.raises(LensSpecError, match="<lensdb>"):
        read_lensdb(text)


def test_missing_file_raises(tmp_path):
    with pytest.raises(LensSpecError, match=r"none\.json: no such file"):
        read_lensdb(tmp_path / "none.json")


def test_a_byte_order_mark_is_dropped(tmp_path, capsys):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + DB.read_bytes())
    assert [e.name for e in read_lensdb(path)] == [e.name for e in read_lensdb(DB)]
    assert main(["lenses", "--db", str(path)]) == 0
    assert "2 of 3 lenses load" in capsys.readouterr().out


@pytest.mark.parametrize(("text", "message"), [
    ("[" * 100_000 + "]" * 100_000, "not valid JSON: arrays or objects nested too deeply"),
    ('{"1": ' + "9" * 100_000 + "}", "not valid JSON: an integer of more than 4300 digits"),
    ("\ufeff{\"1\": nul}", "not valid JSON: Expecting value"),
])
def test_hostile_json_is_one_short_line(tmp_path, capsys, text, message):
    path = tmp_path / "db.json"
    path.write_text(text, "utf-8")
    with pytest.raises(LensSpecError, match=message):
        read_lensdb(path)
    assert main(["lenses", "--db", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"flaregen: error: {path}: ") and err.count("\n") == 1
    assert len(err) < 200


def test_repeated_names_get_the_id():
    data = json.loads(DB.read_text("utf-8"))
    data["7"] = data["1"]
    names = [e.name for e in read_lensdb(json.dumps(data))]
    assert names[0] == "2010-edmund-achromat" and names[-1] == "2010-edmund-achromat-7"
