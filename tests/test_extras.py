"""Optional dependencies: a shot without the farm extra is one clear error naming it."""

from __future__ import annotations

import pytest

from flaregen import extras
from flaregen.cli import main
from flaregen.errors import MissingExtraError
from flaregen.sequence import render_sequence


@pytest.fixture()
def farm_missing(monkeypatch):
    monkeypatch.setitem(extras.EXTRAS, "farm", ("dask", "flaregen_no_such_module"))


def test_a_shot_without_the_farm_extra_names_it(farm_missing, tmp_path, capsys):
    with pytest.raises(MissingExtraError, match=r"pip install 'flaregen\[farm\]'"):
        render_sequence({"lens": "doublet", "frames": 2,
                         "output": str(tmp_path / "f.####.exr")})
    shot = tmp_path / "shot.toml"
    shot.write_text(f'lens = "doublet"\nframes = 2\noutput = "{tmp_path}/f.####.exr"\n')
    assert main(["sequence", str(shot), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "flaregen_no_such_module" in err[0] and "[farm]" in err[0]


def test_the_farm_extra_is_declared():
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    required = " ".join(project["project"]["dependencies"])
    assert "dask" not in required and "distributed" not in required
    assert {"dask", "distributed"} <= {d.split(">")[0] for d in
                                       project["project"]["optional-dependencies"]["farm"]}
