"""Pruning, baking and refitting do what they say, measured against independent evaluations."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import flaregen as fg
from flaregen.accuracy import measure_accuracy
from flaregen.domain import sample_domain
from flaregen.errors import FitError, OptionError
from flaregen.passes import apply_passes, bake, parse_pass, prune, refit
from flaregen.poly import PolySystem, ghost_system


def _position_error(a: PolySystem, b: PolySystem, x: np.ndarray) -> np.ndarray:
    ea, eb = a.evaluate(x), b.evaluate(x)
    return np.hypot(ea[:, 0] - eb[:, 0], ea[:, 1] - eb[:, 1])


@pytest.mark.parametrize("method,kw", [("coefficient", {"threshold": 1e-4}),
                                       ("bound", {"threshold": 1e-3}),
                                       ("budget", {"budget_px": 1.0})])
def test_pruning_removes_terms(doublet, method, kw):
    system = ghost_system(doublet, (2, 0), 5)
    pruned = prune(system, method, **kw)
    assert pruned.terms < system.terms
    assert pruned.info.passes[-1].startswith(method)


@pytest.mark.parametrize("name,ghost,degree", [("doublet", None, 5), ("doublet", (2, 0), 5),
                                               ("double-gauss", (4, 2), 5),
                                               ("double-gauss", None, 7)])
@pytest.mark.parametrize("budget_px", [0.25, 2.0, 10.0])
def test_budget_error_never_exceeds_budget_on_random_domain_samples(name, ghost, degree,
                                                                    budget_px):
    lens = fg.load_lens(name)
    system = ghost_system(lens, ghost, degree)
    pruned = prune(system, "budget", budget_px=budget_px)
    x = sample_domain(lens, 20000, np.random.default_rng(4))
    err_px = _position_error(system, pruned, x) / lens.sensor.pixel_mm
    assert err_px.max() <= budget_px
    # the guarantee is not vacuous: something was removed for the larger budgets
    if budget_px >= 2.0:
        assert pruned.terms < system.terms


def test_budget_in_micrometres(doublet):
    system = ghost_system(doublet, None, 5)
    pruned = prune(system, "budget", budget_um=3.0)
    x = sample_domain(doublet, 20000, np.random.default_rng(8))
    assert _position_error(system, pruned, x).max() <= 3.0e-3
    with pytest.raises(OptionError, match="exactly one"):
        prune(system, "budget", budget_um=1.0, budget_px=1.0)


@pytest.mark.parametrize("name", ["y", "lambda"])
def test_bake_is_exact(doublet, name):
    system = ghost_system(doublet, (2, 1), 5, wavelength_nm=None)
    value = {"y": 3.5, "lambda": 487.0}[name]
    baked = bake(system, name, value)
    assert name not in baked.inputs and baked.n_inputs == 4
    rng = np.random.default_rng(1)
    x = np.column_stack([sample_domain(doublet, 500, rng), rng.uniform(440, 660, 500)])
    full = x.copy()
    full[:, system.inputs.index(name)] = value
    reduced = np.delete(x, system.inputs.index(name), axis=1)
    np.testing.assert_allclose(baked.evaluate(reduced), system.evaluate(full), rtol=1e-12,
                               atol=1e-12)
    if name == "lambda":
        assert baked.info.wavelength_nm == 487.0


def test_parity_removes_only_terms_that_are_zero_to_rounding(double_gauss):
    system = ghost_system(double_gauss, (4, 2), 5)
    assert prune(system, "parity").terms == system.terms  # DA already gives exact zeros
    # add rounding-level noise on every symmetry-forbidden monomial
    rng = np.random.default_rng(0)
    from flaregen.poly.basis import monomial_exponents
    allexp = monomial_exponents(4, 5)
    terms = {}
    for k, name in enumerate(system.outputs):
        rows = [(float(c), tuple(e)) for c, e in system.output_terms(name)]
        present = {e for _, e in rows}
        scale = np.abs(system.coefficients[k]).max()
        rows += [(scale * 1e-17 * rng.normal(), tuple(int(v) for v in e)) for e in allexp
                 if tuple(int(v) for v in e) not in present]
        terms[name] = rows
    noisy = PolySystem.from_terms(system.inputs, terms, info=system.info, roles=system.roles)
    cleaned = prune(noisy, "parity")
    assert noisy.terms > system.terms
    assert cleaned.terms <= system.terms
    for k in range(system.n_outputs):
        kept = {tuple(e) for e in cleaned.exponents[k]}
        assert kept <= {tuple(e) for e in system.exponents[k]}
    x = sample_domain(double_gauss, 2000, rng)
    np.testing.assert_allclose(cleaned.evaluate(x), system.evaluate(x), rtol=1e-12, atol=1e-12)
    # a system that is not symmetric is pruned with a warning
    bad = PolySystem.from_terms(system.inputs, {"x": [(1.0, (1, 0, 0, 0)), (0.5, (0, 1, 0, 0))]})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert prune(bad, "parity").terms == 1
    assert any("symmetry" in str(w.message) for w in caught)


def test_refit_beats_taylor_fivefold_on_doublet_primary_degree_5(doublet):
    system = ghost_system(doublet, None, 5)
    fitted = refit(system, doublet, ghost=None, wavelength_nm=550.0, samples=20000, seed=0)
    taylor_err = measure_accuracy(system).max_px
    refit_err = measure_accuracy(fitted).max_px  # independent samples (other seed)
    assert taylor_err > 5 * refit_err, (taylor_err, refit_err)
    assert fitted.info.note("refit_samples") == 20000
    assert fitted.terms == system.terms


def test_refit_after_budget_recovers_accuracy(doublet):
    system = ghost_system(doublet, None, 5)
    pruned = prune(system, "budget", budget_px=2.0)
    both = refit(pruned)
    assert pruned.terms < system.terms
    assert measure_accuracy(both).max_px < 0.5 * measure_accuracy(pruned).max_px


def test_refit_refuses_with_too_few_landing_rays(double_gauss):
    system = ghost_system(double_gauss, (9, 3), 5)
    with pytest.raises(FitError, match=r"only \d+ of \d+ drawn rays"):
        refit(system, samples=5000, max_draws=20_000)
    with pytest.raises(FitError, match="needs samples >="):
        refit(system, samples=50)


def test_pass_specs_and_registry(doublet):
    system = ghost_system(doublet, (2, 0), 5)
    out = apply_passes(system, ["parity", "budget:0.5px", "coefficient:1e-12"])
    assert [p.split(":")[0] for p in out.info.passes] == ["parity", "budget", "coefficient"]
    assert str(parse_pass("budget:0.25px")) == "budget:0.25px"
    for bad in ("budget:0.25", "nonsense", "bound:abc", "bake:lambda"):
        with pytest.raises(OptionError):
            parse_pass(bad)


def test_cli_accuracy_reports_pruned_and_refitted(capsys):
    from flaregen.cli import main
    code = main(["accuracy", "doublet", "--degree", "3", "--ghosts", "primary", "--prune",
                 "budget:0.25px", "--refit", "--samples", "2000", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0
    assert "taylor" in out and "budget:0.25px+refit" in out
