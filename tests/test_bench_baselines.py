"""The benchmark's baselines and records: the NumPy fast path (monomial chain + GEMM) against
exact sums, the numba Horner baseline, the JSON's compiler record, the new columns, and a
pruning sweep that times exactly the kernels it renders, compiled once."""

from __future__ import annotations

import importlib
from fractions import Fraction

import numpy as np
import pytest

import flaregen as fg
from flaregen.bench.baselines import numba_kernel
from flaregen.bench.kernels import dense_system, run_bench
from flaregen.bench.sweep import run_sweep
from flaregen.build import build
from flaregen.build.cache import Cache
from flaregen.build.compiler import find_compiler, portable_flags, requested_flags
from flaregen.codegen import generate
from flaregen.errors import InputError
from flaregen.kernels import lens_kernels
from flaregen.poly import PolySystem, ghost_system
from flaregen.poly.basis import monomial_exponents
from flaregen.poly.system import EVAL_CHUNK, monomial_values, power_table

SPARSE = PolySystem.from_terms(("a", "b", "c"), {  # x^3 y without x^3: the chain adds it
    "f": [(0.75, (3, 1, 0)), (-2.0, (0, 0, 4)), (1.5, (0, 0, 0))],
    "g": [(3.0, (1, 2, 2)), (0.125, (2, 0, 0))],
    "h": [],
}, input_offset=(0.1, -0.2, 0.3), input_scale=(2.0, 0.5, 1.5))


def _random_system(rng, n_in, n_out, degree, density):
    exps = monomial_exponents(n_in, degree)
    terms = {}
    for k in range(n_out):
        keep = rng.uniform(size=len(exps)) < density
        terms[f"o{k}"] = [(float(rng.normal() * 10.0 ** rng.uniform(-3, 1)), tuple(e))
                          for e, on in zip(exps, keep, strict=True) if on]
    return PolySystem.from_terms([f"v{i}" for i in range(n_in)], terms)


def _abs_sums(system, x):
    powers = power_table(system.normalise_inputs(x), system.degree)
    return np.column_stack([np.abs(monomial_values(powers, e) * c).sum(axis=1)
                            for e, c in zip(system.exponents, system.coefficients, strict=True)])


def _exact(system, u_row):
    """Exact rational value of every output at the (float) normalised inputs ``u_row``."""
    u = [Fraction(float(v)) for v in u_row]
    values = []
    for exps, coefs in zip(system.exponents, system.coefficients, strict=True):
        total = Fraction(0)
        for row, c in zip(exps, coefs, strict=True):
            term = Fraction(float(c))
            for v, e in enumerate(row):
                term *= u[v] ** int(e)
            total += term
        values.append(total)
    return values


def test_fast_evaluate_equals_exact_rational_sums_to_rounding():
    rng = np.random.default_rng(5)
    systems = [SPARSE, _random_system(rng, 3, 2, 5, 0.5), _random_system(rng, 4, 2, 4, 0.4)]
    eps = np.finfo(np.float64).eps
    for system in systems:
        x = rng.uniform(-1.5, 1.5, (40, system.n_inputs))
        got = system.evaluate(x)
        u = system.normalise_inputs(x)
        tol = 4 * max(system.degree, 1) * eps * (_abs_sums(system, x) + 1e-300)
        for i in range(len(x)):
            exact = np.array([float(v) for v in _exact(system, u[i])])
            assert np.all(np.abs(got[i] - exact) <= tol[i]), (system, i, got[i] - exact)


def test_fast_evaluate_matches_direct_sums_over_chunks_and_dtypes(doublet):
    systems = [ghost_system(doublet, (2, 1), 7), dense_system(), SPARSE]
    rng = np.random.default_rng(8)
    for system in systems:
        n = 2 * EVAL_CHUNK + 123  # several chunks and a ragged last one
        x = rng.uniform(-1.0, 1.0, (n, system.n_inputs))
        direct = system.evaluate_direct(x)
        sums = _abs_sums(system, x) + 1e-300
        fast = system.evaluate(x)
        assert fast.shape == (n, system.n_outputs) and fast.dtype == np.float64
        assert np.all(np.abs(fast - direct) <= 8 * system.degree * 2.3e-16 * sums)
        single = system.evaluate(x[3], np.float32)
        assert single.dtype == np.float32 and single.shape == (system.n_outputs,)
        x32 = x.astype(np.float32).astype(np.float64)
        fast32 = system.evaluate(x32, np.float32)
        assert np.all(np.abs(fast32 - system.evaluate_direct(x32))
                      <= 8 * system.degree * 1.2e-7 * (_abs_sums(system, x32) + 1e-30))


def test_chain_holds_every_parent_and_the_coefficients():
    chain = SPARSE.chain
    rows = {tuple(r) for r in chain.exponents}
    assert (3, 0, 0) in rows  # the parent of x^3 y, which no output uses
    assert tuple(chain.exponents[0]) == (0, 0, 0)
    for start, stop, parents, v in chain.steps:
        assert np.all(parents < start)
        lowered = chain.exponents[start:stop].copy()
        lowered[:, v] -= 1
        np.testing.assert_array_equal(lowered, chain.exponents[parents])
    assert chain.matrix.shape == (3, len(chain.exponents))
    assert chain.matrix.sum() == pytest.approx(0.75 - 2.0 + 1.5 + 3.0 + 0.125)
    assert not chain.matrix[2].any()


def test_evaluate_rejects_bad_input():
    with pytest.raises(InputError, match=r"shape \(N, 3\)"):
        SPARSE.evaluate(np.zeros((4, 2)))
    with pytest.raises(InputError, match="float32 or float64"):
        SPARSE.evaluate(np.zeros((4, 3)), np.int32)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_numba_horner_baseline_matches_evaluate(doublet, dtype):
    pytest.importorskip("numba")
    system = ghost_system(doublet, (2, 1), 5)
    kernel, coefs = numba_kernel(system, dtype)
    x = np.random.default_rng(1).uniform(-1, 1, (1000, 4)).astype(dtype)
    out = np.empty((system.n_outputs, len(x)), dtype)
    kernel(np.ascontiguousarray(x.T), out, coefs)
    want = system.evaluate(x.astype(np.float64))
    tol = 64 * np.finfo(dtype).eps * (_abs_sums(system, x.astype(np.float64)) + 1e-30)
    assert np.all(np.abs(out.T - want) <= tol)


def test_numba_baseline_is_skipped_cleanly_without_numba(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_numba(name, *args, **kwargs):
        if name == "numba":
            raise ImportError("no numba here")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_numba)
    assert numba_kernel(SPARSE, "float64") is None


@pytest.fixture(scope="module")
def small_report(doublet):
    tiny = PolySystem.from_terms(("a", "b"), {"f": [(1.0, (0, 0)), (0.5, (2, 1))],
                                              "g": [(2.0, (1, 3))]})
    systems = [("tiny", tiny, None), ("ghost3", ghost_system(doublet, (2, 0), 3), doublet)]
    forms = ("table", "monomial", "horner")
    report = run_bench(systems, forms=forms, threads=(1,), rays=2048, repeats=2,
                       accuracy_samples=500)
    named = {f"{label}_{form}": s for label, s, _ in systems for form in forms}
    module = build(generate(named, form={n: n.rsplit("_", 1)[1] for n in named}))
    return report, module


def test_bench_records_the_compiler_and_the_flags_actually_passed(small_report):
    report, module = small_report
    m = report.machine
    compiler = find_compiler()
    assert m["compiler_argv"] == list(compiler.argv)
    assert m["compiler_version"] == compiler.version
    manifest = Cache().manifest(module.key)
    assert manifest is not None and m["compiler_flags"] == manifest["flags"]
    assert m["compiler_flags_source"] == "build manifest"
    assert m["compiler_flags"] == list(portable_flags(compiler, requested_flags(None).flags))
    assert m["compiler_flags_requested"] == list(requested_flags(None).flags)
    assert m["cpu_model"] and m["fma_peak_gfma_per_s_per_core"] > 0
    assert m["fma_peak_dtype_gfma_per_s_per_core"] == m["fma_peak_gfma_per_s_per_core"]
    assert "default (see" not in str(m)


def test_bench_rows_carry_the_baselines(small_report):
    report, _ = small_report
    by = {(r.system, r.form): r for r in report.rows}
    have_numba = numba_kernel(SPARSE, "float64") is not None
    for r in report.rows:
        mono = by[(r.system, "monomial")]
        assert r.speedup_vs_monomial == pytest.approx(mono.ns_per_ray / r.ns_per_ray)
        assert r.speedup_vs_numpy == pytest.approx(r.numpy_ns_per_ray / r.ns_per_ray)
        assert r.evaluate_ns_per_ray > 0 and r.evaluate_soa_ns_per_ray > 0
        assert r.aos_overhead_ns_per_ray == pytest.approx(r.evaluate_ns_per_ray
                                                          - r.evaluate_soa_ns_per_ray)
        assert (r.numba_ns_per_ray is not None) == have_numba
        if have_numba:
            assert r.speedup_vs_numba == pytest.approx(r.numba_ns_per_ray / r.ns_per_ray)
        assert (r.trace_ns_per_ray is None) == (r.system == "tiny")


def test_sweep_times_the_rendered_kernels_compiled_once(monkeypatch):
    """Cooke triplet ghost (1, 0): a path that a rim vignettes (the doublet's do not)."""
    objects = importlib.import_module("flaregen.build.objects")

    compiled: list[str] = []
    real = objects.compile_object

    def counting(*args, **kwargs):
        label = kwargs.get("label", args[6] if len(args) > 6 else "")
        if not any(word in str(label) for word in ("fg_abi", "registry")):
            compiled.append(str(label))
        return real(*args, **kwargs)

    monkeypatch.setattr(objects, "compile_object", counting)
    levels = (("bound", "1e-1"),)
    lens = fg.load_lens("cooke-triplet")
    rows = run_sweep(lens, (1, 0), 3, rays=1024, repeats=2, levels=levels, samples=20000)
    assert [r.method for r in rows] == ["none", "bound"]
    for row, passes in zip(rows, ((), ("bound:1e-1",)), strict=True):
        (system,) = lens_kernels(lens, degree=3, wavelengths=1, prune=list(passes),
                                 primary=False, ghosts=[(1, 0)]).values()
        assert row.terms == system.terms  # the rendered system, rim outputs and all
    assert any(o.startswith("rim") for o in system.outputs)
    assert len(compiled) <= len(rows)  # each level's kernel at most once, renders hit the cache


def test_float64_bench_has_the_same_columns():
    tiny = PolySystem.from_terms(("a", "b"), {"f": [(1.0, (0, 0)), (0.5, (2, 1))]})
    report = run_bench([("tiny", tiny, None)], forms=("monomial", "horner"), dtype="float64",
                       rays=1024, repeats=1)
    m = report.machine
    assert m["fma_peak_dtype_gfma_per_s_per_core"] == pytest.approx(
        m["fma_peak_gfma_per_s_per_core"] / 2)
    for r in report.rows:
        assert r.dtype == "float64" and r.numpy_ns_per_ray > 0
        assert r.speedup_vs_monomial is not None and r.aos_overhead_ns_per_ray is not None
        ops = r.muls + r.adds + r.fmas
        assert r.fma_peak_fraction == pytest.approx(
            ops / r.ns_per_ray / m["fma_peak_dtype_gfma_per_s_per_core"])
