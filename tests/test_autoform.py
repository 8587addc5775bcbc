"""Form ``auto``: a form per kernel structure from the candidates, timed once per cache."""

from __future__ import annotations

import json

import numpy as np
import pytest

import flaregen as fg
from flaregen.build import autoform
from flaregen.cli import main
from flaregen.codegen import generate
from flaregen.errors import OptionError
from flaregen.poly.system import PolySystem


@pytest.fixture(scope="module")
def doublet_kernels(doublet):
    # the primary path and one ghost at two wavelengths: rotationally symmetric outputs
    return fg.lens_kernels(doublet, degree=3, wavelengths=2, ghosts=[(2, 0)])


def test_auto_picks_a_candidate_per_structure_and_caches_it(doublet_kernels, tmp_path,
                                                           compiler):
    before = autoform.timed_groups()
    first = autoform.choose_forms(doublet_kernels, "float32", cache_dir=tmp_path)
    assert set(first.forms) == set(doublet_kernels)
    assert set(first.forms.values()) <= set(autoform.CANDIDATES)
    # both paths have outputs in the invariants: two candidates each, timed side by side
    assert first.measured == len(first.timings) >= 1
    for timing in first.timings.values():
        assert set(timing) == {"horner", "invariant"} and min(timing.values()) > 0
    assert autoform.timed_groups() == before + first.measured
    # the wavelengths of a path share its structure, so they share its form
    for path in ("p", "g2_0"):
        assert first.forms[f"{path}_w00"] == first.forms[f"{path}_w01"]
    records = [json.loads(p.read_text()) for p in (tmp_path / "forms").glob("*.json")]
    assert len(records) == first.measured
    assert all(r["form"] == min(r["ns_per_ray"], key=r["ns_per_ray"].get) for r in records)

    again = autoform.choose_forms(doublet_kernels, "float32", cache_dir=tmp_path)
    assert autoform.timed_groups() == before + first.measured  # nothing timed
    assert again.measured == 0 and again.forms == first.forms
    assert "from the cache" in again.describe()


def test_a_system_without_invariant_outputs_takes_horner_untimed(tmp_path):
    rng = np.random.default_rng(3)
    system = PolySystem.from_terms(("a", "b"), {
        "f": [(float(rng.normal()), (i, j)) for i in range(4) for j in range(4 - i)]})
    before = autoform.timed_groups()
    choice = autoform.choose_forms({"k": system}, cache_dir=tmp_path)
    assert choice.forms == {"k": "horner"} and choice.measured == 0 and not choice.timings
    assert autoform.timed_groups() == before


def test_a_warm_build_times_nothing(tmp_path, capsys, compiler):
    cache = str(tmp_path)
    args = ["build", "doublet", "--degree", "3", "--wavelengths", "1", "--form", "auto",
            "--cache", cache, "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "auto:" in out and "timed" in out and "forms: " in out
    before = autoform.timed_groups()
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "from the cache" in out and "cache hit" in out
    assert autoform.timed_groups() == before


def test_bad_form_names_are_refused_clearly(doublet_kernels, capsys):
    with pytest.raises(SystemExit) as exit_:  # argparse: usage and exit status 2
        main(["build", "doublet", "--form", "hornr", "--quiet"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--form" in err and "'hornr'" in err and "auto" in err and "invariant" in err
    with pytest.raises(OptionError, match=r"form must be one of .*auto"):
        fg.render_scene("doublet", None, form="fastest", width=64)
    with pytest.raises(OptionError, match="'auto' is chosen by timing"):
        generate(doublet_kernels, form="auto")
    with pytest.raises(OptionError, match="unknown form 'nope'"):
        generate(doublet_kernels, form={name: "nope" for name in doublet_kernels})


def test_a_render_with_auto_equals_fixed_forms_within_rounding(compiler):
    options = dict(width=96, wavelengths=2, samples=20000)
    auto = fg.render_scene("doublet", None, form="auto", **options)
    forms = dict(f.split(":") for f in auto.metadata["kernel_forms"].split(","))
    assert set(forms) <= set(autoform.CANDIDATES) and auto.metadata["form"] == "auto"
    for form in autoform.CANDIDATES:
        fixed = fg.render_scene("doublet", None, form=form, **options)
        assert fixed.metadata["kernel_forms"].startswith(f"{form}:")
        a, b = auto.image.ravel().astype(np.float64), fixed.image.ravel().astype(np.float64)
        cosine = a @ b / np.sqrt((a @ a) * (b @ b))
        assert cosine >= 0.999999, (form, cosine)
