"""Ghosts ranked by what reaches the sensor: the ranking render's energies against a
brute-force trace of the whole front aperture (tests/reference.py), top:N and --layers by
that ranking, ghosts named on the command line, ``ghosts --sort`` and ``report ghosts``."""

from __future__ import annotations

import numpy as np
import pytest

from flaregen.cli import main
from flaregen.errors import OptionError
from flaregen.render import PointLight, rank_ghosts, render_scene
from flaregen.render.png import decode_png

from .reference import reference_power

LIGHT = PointLight(5.0, 2.5)
# (9, 4): a Fresnel estimate like the others', but no ray of it reaches the sensor at f/11
GHOSTS = ((8, 4), (9, 4), (4, 0), (10, 8), (2, 0))
BARE = {"fstop": 11.0, "wavelengths": 1, "fresnel": "normal", "lambert": False,
        "gamut_fix": False, "starburst": 0.0, "ghosts": GHOSTS}
CLI = ["--fstop", "11", "--wavelengths", "1", "--fresnel", "normal", "--light", "5,2.5",
       "--ghosts", " ".join(",".join(map(str, g)) for g in GHOSTS), "--quiet"]


@pytest.fixture(scope="module")
def ranking(double_gauss):
    return rank_ghosts(double_gauss, LIGHT, **BARE)


@pytest.fixture(scope="module")
def brute(double_gauss):
    return {g: reference_power(double_gauss, g, 11.0, LIGHT, 160, 90, side=500)
            for g in GHOSTS}


def test_ranking_energies_are_the_brute_force_powers(ranking, brute):
    assert sorted(ranking.paths) == sorted(GHOSTS)
    by_energy = sorted(GHOSTS, key=lambda g: -brute[g])
    assert ranking.paths[:4] == by_energy[:4]
    for g in ranking.ghosts:
        if brute[g.path] == 0:
            assert g.energy == 0 and g.share == 0, g
        else:
            assert g.energy == pytest.approx(brute[g.path], rel=0.03), g
    assert sum(g.share for g in ranking.ghosts) == pytest.approx(1.0)
    dark = next(g for g in ranking.ghosts if g.path == (9, 4))
    assert dark.energy == 0 and dark.fresnel > 1e-3  # the estimate sees light: none lands


def test_top_n_and_layers_follow_the_ranking(double_gauss, ranking, brute):
    top = render_scene(double_gauss, LIGHT, width=160, select="top:2", layers=2, **BARE)
    best = sorted(GHOSTS, key=lambda g: -brute[g])[:2]
    rendered = [tuple(map(int, p.split(","))) for p in top.metadata["paths"].split(";")[1:]]
    assert sorted(rendered) == sorted(best)
    assert list(top.layers) == ["primary", *("ghost_" + "_".join(map(str, g)) for g in best)]
    for g in best:  # each layer holds its ghost's energy
        layer = top.layers["ghost_" + "_".join(map(str, g))]
        assert float(layer.sum()) == pytest.approx(brute[g], rel=0.03)
    assert top.stats["ranking_seconds"] > 0


def test_min_fraction_keeps_the_ghosts_near_the_brightest(double_gauss, ranking):
    result = render_scene(double_gauss, LIGHT, width=160, select="min:0.5", **BARE)
    top = ranking.ghosts[0].energy
    expected = {g.path for g in ranking.ghosts if g.energy >= 0.5 * top}
    rendered = {tuple(map(int, p.split(","))) for p in result.metadata["paths"].split(";")[1:]}
    assert rendered == expected


def test_ghosts_named_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "one.exr"
    assert main(["render", "--lens", "double-gauss", *CLI[:-3], "--ghosts", "10,8",
                 "--width", "160", "--quiet", "--out", str(out)]) == 0
    assert "2 paths" in capsys.readouterr().out  # the primary image and (10, 8)
    for bad, said in (("10", "ghost selection"), ("top:x", "ghost selection"),
                      ("10,11", "(10, 11)")):
        try:
            code = main(["render", "--lens", "double-gauss", "--ghosts", bad, "--quiet",
                         "--out", str(out)])
        except SystemExit as exc:  # argparse refuses the grammar itself
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and said in err and "Traceback" not in err, err


def test_ghosts_sort_prints_surfaces_shares_and_fresnel_rank(ranking, capsys):
    assert main(["ghosts", "double-gauss", "--sort", *CLI]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line for line in lines if line.startswith("   ")]
    assert len(rows) == len(GHOSTS)
    first = rows[0].split()
    assert first[0] == "1" and " ".join(first[1:3]) == str(ranking.paths[0])
    # the command keeps the Lambert cosine the fixture leaves out: shares within 0.2 points
    assert float(first[3].rstrip("%")) == pytest.approx(100 * ranking.ghosts[0].share, abs=0.2)
    assert "then S" in rows[0] and "air" in rows[0]
    assert lines[-1].startswith("1 of 5 ghosts put no energy")


def test_report_ghosts_writes_the_table_and_a_sheet(tmp_path, capsys):
    sheet = tmp_path / "ghosts.png"
    assert main(["report", "ghosts", "double-gauss", *CLI, "--png", str(sheet),
                 "--columns", "3"]) == 0
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    assert len(table) == 1 + len(GHOSTS)  # the head and a row per ghost
    image = decode_png(sheet.read_bytes(), "sheet", 4096)
    assert image.shape == (2 * 90 + 3 * 4, 3 * 160 + 4 * 4, 3)  # two rows of three tiles


def test_api_options_are_checked(double_gauss):
    with pytest.raises(OptionError, match="ghost selection"):
        rank_ghosts(double_gauss, LIGHT, select="brightest")


def test_energy_ranking_differs_from_the_fresnel_one(ranking):
    by_fresnel = sorted(ranking.ghosts, key=lambda g: -g.fresnel)
    assert by_fresnel[0].path != ranking.paths[0]
    assert np.isfinite([g.peak for g in ranking.ghosts]).all()
    assert len(repr(ranking)) < 200


@pytest.mark.slow
def test_the_default_scenes_most_visible_ghost_gets_its_layer(double_gauss):
    from flaregen.render.default_source import DEFAULT_LIGHT, DEFAULT_SCENE

    scene = {k: v for k, v in DEFAULT_SCENE.items() if k != "lens"}
    ranking = rank_ghosts(double_gauss, DEFAULT_LIGHT, **scene)
    peaks = sorted(ranking.ghosts, key=lambda g: -g.peak)
    assert peaks[0].path == (10, 8) and peaks[0].peak > 5 * peaks[1].peak
    assert (10, 8) in ranking.paths[:8]  # --layers 8 gives it a layer
    by_fresnel = [g.path for g in sorted(ranking.ghosts, key=lambda g: -g.fresnel)]
    assert (10, 8) not in by_fresnel[:8]  # the Fresnel order put it in rest
    dark = {g.path for g in ranking.ghosts if g.energy == 0}
    assert {(9, 4), (9, 0), (9, 6), (9, 2), (9, 1)} <= dark and len(dark) >= 10
