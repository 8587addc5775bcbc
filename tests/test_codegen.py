"""Code generation: golden strings, structure of each form, determinism, and compiled kernels of
every form and dtype against PolySystem.evaluate."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

import flaregen as fg
from flaregen.build import build
from flaregen.codegen import FORMS, generate, lower
from flaregen.codegen.emit import MAX_PIECES, PIECE_CHUNK
from flaregen.codegen.printer import CppPrinter, format_literal
from flaregen.errors import OptionError
from flaregen.poly import PolySystem, ghost_system
from flaregen.poly.piecewise import PiecewiseSystem

TINY = PolySystem.from_terms(("a", "b"), {
    "f": [(2.0, (0, 0)), (0.5, (1, 0)), (-1.25, (1, 1))],
    "g": [(3.0, (0, 2))],
})


def test_literals_read_back_exactly_and_are_suffixed():
    assert format_literal(0.1, "float32") == "0.1f"
    assert format_literal(2.0, "float64") == "2.0"
    assert format_literal(-1.5e-20, "float64") == "-1.5e-20"
    assert format_literal(-2.1828342080211884, "float32") == "-2.1828341f"
    rng = np.random.default_rng(4)
    for v in rng.standard_normal(2000) * 10.0 ** rng.integers(-30, 30, 2000):
        # the literal reads back as the value rounded to each dtype, bit for bit
        assert np.float32(float(format_literal(v, "float32")[:-1])) == np.float32(v)
        assert float(format_literal(v, "float64")) == v
    with pytest.raises(ValueError):
        format_literal(float("nan"), "float32")
    with pytest.raises(ValueError, match="overflows float32"):
        format_literal(1e39, "float32")


def test_golden_horner_body_of_a_tiny_system():
    lowered = lower(TINY, "horner")
    lines = CppPrinter("float64").statements(lowered.statements)
    assert lines == [
        "    const double u0 = in[0];",
        "    const double u1 = in[1];",
        "    const double p2 = u1 * u1;",  # the products factored by, shared, first
        "    const double t0 = u1 * C[0] + C[1];",
        "    const double t1 = u0 * t0 + C[2];",
        "    out[0] = t1;",
        "    const double t3 = p2 * C[3];",  # b^2 is a factor: one multiplication
        "    out[1] = t3;",
    ]
    np.testing.assert_array_equal(lowered.coefficients, [-1.25, 0.5, 2.0, 3.0])


def test_golden_body_for_a_value_type():
    """Piecewise units print the body for a type R (one ray or a vector of rays): every
    assigned value, constants too, goes through fg_as<R>."""
    lines = CppPrinter("float32", "R").statements(lower(TINY, "horner").statements)
    assert lines[:4] == ["    const R u0 = fg_as<R>(in[0]);", "    const R u1 = fg_as<R>(in[1]);",
                         "    const R p2 = fg_as<R>(u1 * u1);",
                         "    const R t0 = fg_as<R>(u1 * C[0] + C[1]);"]
    assert lines[5] == "    out[0] = fg_as<R>(t1);"


def test_golden_shared_body_of_a_tiny_system():
    lines = CppPrinter("float32").statements(lower(TINY, "shared").statements)
    assert lines == [
        "    const float u0 = in[0];",
        "    const float u1 = in[1];",
        "    const float m0 = u1 * u0;",
        "    const float m1 = u1 * u1;",
        "    const float s0_2 = C[0];",
        "    const float s1_3 = C[1] * m1;",
        "    const float s0_4 = C[2] * u0 + s0_2;",
        "    const float s0_5 = C[3] * m0 + s0_4;",
        "    out[0] = s0_5;",
        "    out[1] = s1_3;",
    ]


def _kernel_text(system, form, dtype="float32"):
    sources = generate({"k": system}, form=form, dtype=dtype)
    return sources.text(f"{sources.kernels[0].unit}.cpp")


def _body(text: str) -> str:
    start = text.index("inline void body(")
    return text[start:text.index("}  // namespace", start)]


@pytest.fixture(scope="module")
def ghost5(doublet):
    return ghost_system(doublet, (2, 0), 5)


@pytest.mark.parametrize("form", ["shared", "horner"])
def test_straight_line_forms_have_no_pow_branch_or_loop(ghost5, form):
    body = _body(_kernel_text(ghost5, form))
    for banned in (r"\bpow\b", r"\bif\b", r"\?", r"\bfor\b", r"\bwhile\b", "fg_ipow"):
        assert not re.search(banned, body), banned
    # one output store per output, coefficients read from the packed array
    assert len(re.findall(r"out\[\d+\] = ", body)) == ghost5.n_outputs
    assert "C[" in body


def test_naive_and_table_are_what_they_claim(ghost5):
    naive = _body(_kernel_text(ghost5, "naive"))
    assert naive.count("fg_ipow(") >= ghost5.terms and "for (" not in naive
    table = _kernel_text(ghost5, "table")
    body = _body(table)
    assert body.count("for (int t = S[") == ghost5.n_outputs  # one term loop per output
    assert "const int E_data[" in table and "const int S_data[" in table
    assert "fg_launder(E_data)" in table  # the tables stay data: no constant folding
    assert "fg_ipow" not in body


def test_coefficients_live_in_a_packed_array(ghost5):
    sources = generate({"k": ghost5}, form="horner")
    text = sources.text(f"{sources.kernels[0].unit}.cpp")
    assert "fg_launder(coef)" in text
    # the unit holds no floating literal: its coefficients are data in the registry
    assert not re.search(r"\d\.\d+e?-?\d*f", text)
    registry = sources.text("registry.cpp")
    # the registry holds them as assembler data: the float32 bits of every value, in order
    # of the unit's slots, the block padded to 64 bytes
    words = [int(w, 16) for line in re.findall(r'"\.long ([0-9a-fx,]+)', registry)
             for w in line.split(",")]
    assert len(words) == -(-ghost5.terms // 16) * 16
    values = np.array(words, dtype=np.uint32).view(np.float32)
    packed = np.sort(np.abs(np.concatenate(ghost5.coefficients)).astype(np.float32))
    np.testing.assert_array_equal(np.sort(np.abs(values[:ghost5.terms])), packed)
    assert "fg_coefficients + 0" in registry


def test_generation_is_deterministic(ghost5, tmp_path):
    a = generate({"g": ghost5, "h": TINY}, form="shared", out=tmp_path / "a")
    b = generate({"g": ghost5, "h": TINY}, form="shared", out=tmp_path / "b")
    assert a.files == b.files
    for name, text in a.files:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        assert text.encode() == (tmp_path / "a" / name).read_bytes()


def test_bad_generate_input():
    with pytest.raises(OptionError, match=r"\[A-Za-z_\]"):
        generate({"not ok": TINY})
    with pytest.raises(OptionError, match="unknown form"):
        generate({"k": TINY}, form="fast")
    with pytest.raises(OptionError, match="dtype"):
        generate({"k": TINY}, dtype="float16")


def test_cost_model_counts(ghost5):
    costs = {form: lower(ghost5, form).cost for form in FORMS}
    # every form of the terms does at least one multiply-add per term; Horner one FMA per
    # term and a few shared products (the squares and cross products it factors by)
    for form, c in costs.items():
        if form != "invariant":
            assert c.fmas + c.adds >= ghost5.terms - ghost5.n_outputs, form
    assert costs["horner"].fmas == ghost5.terms - ghost5.n_outputs
    assert costs["horner"].muls <= 10 and costs["horner"].adds == 0
    assert costs["naive"].muls > costs["shared"].muls
    # the invariant form: 20 coefficients per vector output pair instead of 80 terms
    inv = costs["invariant"]
    assert inv.muls + inv.fmas + inv.adds < 0.35 * ghost5.terms


# --- compiled kernels against PolySystem.evaluate -------------------------------------------
def _random_system(rng, n_in, n_out, degree, density):
    from flaregen.poly.basis import monomial_exponents
    exps = monomial_exponents(n_in, degree)
    names = [f"v{i}" for i in range(n_in)]
    terms = {}
    for k in range(n_out):
        keep = rng.uniform(size=len(exps)) < density
        keep[0] = True
        terms[f"o{k}"] = [(float(rng.normal() * 10.0 ** rng.uniform(-3, 1)), tuple(e))
                          for e, on in zip(exps, keep, strict=True) if on]
    offset = rng.uniform(-0.5, 0.5, n_in) if rng.uniform() < 0.5 else None
    scale = rng.uniform(0.5, 2.0, n_in) if offset is not None else None
    return PolySystem.from_terms(names, terms, input_offset=offset, input_scale=scale)


def _systems():
    rng = np.random.default_rng(2024)
    doublet = fg.load_lens("doublet")
    dg = fg.load_lens("double-gauss")
    out = {
        "r3": _random_system(rng, 3, 1, 4, 0.6),
        "r4": _random_system(rng, 4, 8, 3, 0.9),
        "r5": _random_system(rng, 5, 3, 5, 0.3),
        "r6": _random_system(rng, 6, 2, 4, 0.2),
        "ghost": ghost_system(doublet, (2, 1), 4),
        "dgghost": ghost_system(dg, (8, 2), 3, wavelength_nm=None),
    }
    return out


@pytest.fixture(scope="session")
def compiled(tmp_path_factory, compiler):
    """Per (dtype, forms): the systems and their module with one kernel per system and
    form (built once per session)."""
    systems, modules = _systems(), {}

    def module(dtype: str, forms: tuple[str, ...]):
        if (dtype, forms) not in modules:
            named = {f"{n}_{f}": s for n, s in systems.items() for f in forms}
            kinds = {f"{n}_{f}": f for n in systems for f in forms}
            modules[dtype, forms] = build(generate(named, form=kinds, dtype=dtype))
        return modules[dtype, forms]
    return systems, module


def _inputs(system, rng, n=257):
    x = rng.uniform(-1.0, 1.0, (n, system.n_inputs))
    if "lambda" in system.inputs:
        x[:, system.inputs.index("lambda")] = rng.uniform(440, 660, n)
    return x


def _bound(system, x, eps):
    """Rounding bound: 8 * degree * eps * sum over terms of |c * m(u)|, per output."""
    from flaregen.poly.system import monomial_values, power_table
    u = system.normalise_inputs(x)
    powers = power_table(u, system.degree)
    sums = np.column_stack([np.abs(monomial_values(powers, e) * c).sum(axis=1)
                            for e, c in zip(system.exponents, system.coefficients, strict=True)])
    return 8 * max(system.degree, 1) * eps * (sums + 1e-30) + 4 * eps * np.abs(
        system.evaluate(x))


@pytest.mark.parametrize("dtype,forms", [
    ("float32", tuple(FORMS)), ("float64", ("horner",)),
    pytest.param("float64", tuple(FORMS), marks=pytest.mark.slow)])
def test_compiled_kernels_match_evaluate_in_batch_and_per_ray(compiled, dtype, forms):
    systems, build_module = compiled
    module = build_module(dtype, forms)
    eps = np.finfo(dtype).eps
    rng = np.random.default_rng(7)
    for name, system in systems.items():
        x = _inputs(system, rng)
        want = system.evaluate(x)
        if dtype == "float32":
            x = x.astype(np.float32).astype(np.float64)  # the kernel sees rounded inputs
            want = system.evaluate(x)
        tol = _bound(system, x, eps)
        for form in forms:
            kname = f"{name}_{form}"
            batch = module.evaluate(kname, x)
            scalar = module.evaluate_scalar(kname, x)
            assert batch.dtype == np.dtype(dtype)
            assert np.all(np.abs(batch - want) <= tol), (kname, np.abs(batch - want).max())
            assert np.all(np.abs(scalar - want) <= tol), (kname, np.abs(scalar - want).max())


def _tiny_pieces() -> PiecewiseSystem:
    """TINY's structure on a 2 x 2 grid over [-1, 1]^2 (pieces 0..3, row-major), each piece
    with its own coefficients and normalisation (its box to [-1, 1])."""
    pieces, boxes = [], []
    for p, (ia, ib) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        lo = np.array([-1.0 + ia, -1.0 + ib])
        terms = {"f": [(2.0 + p, (0, 0)), (0.5 - p, (1, 0)), (-1.25 * (p + 1), (1, 1))],
                 "g": [(3.0 - 2 * p, (0, 2))]}
        pieces.append(PolySystem.from_terms(("a", "b"), terms, input_offset=lo + 0.5,
                                            input_scale=(0.5, 0.5)))
        boxes.append(np.column_stack([lo, lo + 1.0]))
    return PiecewiseSystem(tuple(pieces), (-1.0, -1.0), (1.0, 1.0), (2, 2),
                           np.arange(4).reshape(2, 2), np.array(boxes))


@pytest.mark.parametrize("form", sorted(FORMS))
def test_compiled_piecewise_units_of_every_form(form):
    """A piecewise unit in every form (its body printed for vectors of rays) against each
    ray's piece, found by box containment, evaluated in NumPy: rays in random order over two
    chunks, and short batches."""
    system = _tiny_pieces()
    module = build(generate({"pw": system}, form=form, dtype="float64"))
    x = np.random.default_rng(5).uniform(-1.0, 1.0, size=(PIECE_CHUNK + 300, 2))
    inside = np.all((x[:, None, :] >= system.boxes[None, :, :, 0])
                    & (x[:, None, :] < system.boxes[None, :, :, 1]), axis=2)
    which = inside.argmax(axis=1)
    expected = np.empty((len(x), 2))
    for p, piece in enumerate(system.pieces):
        expected[which == p] = piece.evaluate(x[which == p])
    for rays in (slice(None), slice(0, 3)):
        np.testing.assert_allclose(module.evaluate("pw", x[rays]), expected[rays], rtol=0,
                                   atol=1e-12)
    np.testing.assert_allclose(module.evaluate_scalar("pw", x[:50]), expected[:50], rtol=0,
                               atol=1e-12)


def test_a_piecewise_kernel_has_at_most_max_pieces():
    system = _tiny_pieces()
    many = replace(system, pieces=system.pieces * (MAX_PIECES // 4 + 1),
                   table=np.zeros((2, 2), dtype=int))
    with pytest.raises(OptionError, match=f"at most {MAX_PIECES} pieces"):
        generate({"pw": many})


def test_registry_describes_the_kernels(compiled):
    systems, module = compiled
    info = module("float32", tuple(FORMS)).kernel("ghost_horner")
    ghost = systems["ghost"]
    assert info.form == "horner" and info.dtype == "float32"
    assert info.inputs == ghost.inputs and info.outputs == ghost.outputs
    assert info.terms_per_output == ghost.terms_per_output
    assert info.reflections == (2, 1) and info.wavelength_nm == 550.0
    assert module("float64", ("horner",)).kernel("dgghost_horner").wavelength_nm is None
    assert info.fmas > 0


def test_batch_kernels_are_vectorised(compiled):
    """The batch loop of a straight-line kernel uses 512-bit (zmm) or at least 256-bit
    registers when the compiler targets this machine."""
    import shutil
    import subprocess
    _, module = compiled
    if shutil.which("objdump") is None:
        pytest.skip("objdump not available")
    so = module("float32", tuple(FORMS)).path
    dump = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(so)], capture_output=True,
                          text=True).stdout
    unit = module("float32", tuple(FORMS)).kernel("ghost_horner").unit
    section = dump[dump.index(f"<{unit}_batch>:"):]
    section = section[:section.index("\n\n")]
    assert re.search(r"%[yz]mm\d+", section), "batch loop is not vectorised"
