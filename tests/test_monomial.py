"""The ``monomial`` form (lentil-style sums of coefficient times compile-time powers): golden
text, structure, cost model, compiled kernels against PolySystem.evaluate up to degree 7 in
both dtypes, and an inlined, vectorised, call-free batch loop at degree 7."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

import flaregen as fg
from flaregen.build import build
from flaregen.codegen import FORMS, generate, ir, lower
from flaregen.codegen.printer import CppPrinter
from flaregen.poly import PolySystem, ghost_system
from flaregen.poly.basis import monomial_exponents

TINY = PolySystem.from_terms(("a", "b"), {
    "f": [(2.0, (0, 0)), (0.5, (1, 0)), (-1.25, (3, 2))],
    "g": [(3.0, (0, 2))],
})


def test_monomial_is_a_registered_form():
    assert "monomial" in FORMS
    assert {"naive", "table", "shared", "horner"} <= set(FORMS)


def test_golden_monomial_body_of_a_tiny_system():
    lowered = lower(TINY, "monomial")
    assert CppPrinter("float32").statements(lowered.statements) == [
        "    const float u0 = in[0];",
        "    const float u1 = in[1];",
        "    float acc0 = 0.0f;",
        "    acc0 += C[0];",
        "    acc0 += C[1] * u0;",
        "    acc0 += C[2] * fg_pow<3>(u0) * fg_pow<2>(u1);",
        "    out[0] = acc0;",
        "    float acc1 = 0.0f;",
        "    acc1 += C[3] * fg_pow<2>(u1);",
        "    out[1] = acc1;",
    ]
    np.testing.assert_array_equal(lowered.coefficients, [2.0, 0.5, -1.25, 3.0])


def test_pow_cost_counts_each_power_once():
    assert [ir.pow_multiplies(e) for e in range(1, 9)] == [0, 1, 2, 2, 3, 3, 4, 3]
    # u0^3 (u0^2, u0^3) and u1^2 (u1^2): three products, each term's coefficient one
    # multiplication (C[2] * u0^3) and three FMAs
    assert lower(TINY, "monomial").cost == ir.Cost(muls=3 + 1, adds=1, fmas=3)
    with pytest.raises(ValueError, match="exponent"):
        CppPrinter("float64").expr(ir.Pow(ir.Var("x"), 0))


def _body(text: str) -> str:
    start = text.index("inline void body(")
    return text[start:text.index("}  // namespace", start)]


def test_monomial_body_is_straight_line_with_compile_time_powers(doublet):
    system = ghost_system(doublet, (2, 1), 7)
    sources = generate({"k": system}, form="monomial")
    body = _body(sources.text(f"{sources.kernels[0].unit}.cpp"))
    for banned in (r"\bpow\(", r"\bif\b", r"\?", r"\bfor\b", r"\bwhile\b", "fg_ipow"):
        assert not re.search(banned, body), banned
    assert body.count("acc") >= system.terms  # one accumulation per term
    exponents = {int(e) for e in re.findall(r"fg_pow<(\d+)>", body)}
    assert exponents == {int(e) for table in system.exponents for e in table.ravel() if e > 1}


def _random_system(rng, n_in, n_out, degree, density, normalised):
    exps = monomial_exponents(n_in, degree)
    terms = {}
    for k in range(n_out):
        keep = rng.uniform(size=len(exps)) < density
        keep[0] = keep[-1] = True  # a constant and a top-degree term
        terms[f"o{k}"] = [(float(rng.normal() * 10.0 ** rng.uniform(-3, 1)), tuple(e))
                          for e, on in zip(exps, keep, strict=True) if on]
    offset = rng.uniform(-0.5, 0.5, n_in) if normalised else None
    scale = rng.uniform(0.5, 2.0, n_in) if normalised else None
    return PolySystem.from_terms([f"v{i}" for i in range(n_in)], terms, input_offset=offset,
                                 input_scale=scale)


def _systems():
    rng = np.random.default_rng(715)
    doublet = fg.load_lens("doublet")
    return {
        "r3d7": _random_system(rng, 3, 2, 7, 0.5, False),
        "r4d7": _random_system(rng, 4, 3, 7, 0.2, True),
        "r5d4": _random_system(rng, 5, 4, 4, 0.6, True),
        "ghost7": ghost_system(doublet, (2, 1), 7),
        "ghost5": ghost_system(doublet, (2, 1), 5),
    }


@pytest.fixture(scope="module")
def monomial_modules(compiler):
    systems = _systems()
    named = {f"{name}_monomial": s for name, s in systems.items()}
    return systems, {dtype: build(generate(named, form="monomial", dtype=dtype))
                     for dtype in ("float32", "float64")}


def _bound(system, x, eps):
    """8 * degree * eps * sum over terms of |c * m(u)| (+ 4 eps |value|), per output."""
    from flaregen.poly.system import monomial_values, power_table

    powers = power_table(system.normalise_inputs(x), system.degree)
    sums = np.column_stack([np.abs(monomial_values(powers, e) * c).sum(axis=1)
                            for e, c in zip(system.exponents, system.coefficients, strict=True)])
    return 8 * max(system.degree, 1) * eps * (sums + 1e-30) + 4 * eps * np.abs(
        system.evaluate_direct(x))


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_monomial_kernels_match_evaluate(monomial_modules, dtype):
    systems, modules = monomial_modules
    module = modules[dtype]
    eps = np.finfo(dtype).eps
    rng = np.random.default_rng(99)
    for name, system in systems.items():
        x = rng.uniform(-1.0, 1.0, (300, system.n_inputs)).astype(dtype).astype(np.float64)
        want = system.evaluate(x)
        tol = _bound(system, x, eps)
        for got in (module.evaluate(f"{name}_monomial", x),
                    module.evaluate_scalar(f"{name}_monomial", x)):
            assert got.dtype == np.dtype(dtype)
            assert np.all(np.abs(got - want) <= tol), (name, np.abs(got - want).max())


def _batch_disassembly(path, symbol: str) -> str:
    """The objdump text of the function ``symbol`` in the shared library ``path``."""
    dump = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(path)],
                          capture_output=True, text=True, check=True).stdout
    section = dump[dump.index(f"<{symbol}>:"):]
    return section[:section.index("\n\n")]


def test_degree7_monomial_batch_loop_is_inlined_and_vectorised(monomial_modules):
    """No call is left in the degree-7 batch entry point (fg_pow is unrolled and inlined at
    every exponent) and the loop uses vector registers."""
    if shutil.which("objdump") is None:
        pytest.skip("objdump not available")
    _, modules = monomial_modules
    for dtype in ("float32", "float64"):
        module = modules[dtype]
        unit = module.kernel("ghost7_monomial").unit
        code = _batch_disassembly(module.path, f"{unit}_batch")
        assert not re.search(r"\bcall", code), f"{dtype}: a call survives in the batch loop"
        assert re.search(r"%[yz]mm\d+", code), f"{dtype}: batch loop is not vectorised"
