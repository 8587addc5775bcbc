"""No user text reaches generated code; structure is code, coefficients are data; range checks.

The injection payloads are the adversarial review's reproducers: a lens name or ``.fx`` file
name that ends a C++ comment and calls ``std::system``, and input/output names that end a C
string literal. Each test proves the payload did not run (no marker file appears).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import flaregen as fg
from flaregen.codegen import generate
from flaregen.codegen.checks import RangeWarning
from flaregen.errors import OptionError
from flaregen.lens import lens_from_dict

PAYLOAD = 'x\n#include <cstdlib>\nstatic int q = std::system("touch {marker}");\n//'


def _lens_spec(name: str) -> dict:
    return {"name": name, "entrance_radius": 10.0, "surfaces": [
        {"radius": 65.22, "thickness": 9.6, "medium": "N-SSK8", "semi_aperture": 20.0},
        {"radius": -62.03, "thickness": 4.2, "medium": "N-SF10", "semi_aperture": 20.0},
        {"radius": -1240.67, "thickness": 110.0, "medium": "air", "semi_aperture": 20.0}]}


def test_lens_name_never_reaches_generated_code(tmp_path):
    marker = tmp_path / "PWNED"
    lens = lens_from_dict(_lens_spec(PAYLOAD.format(marker=marker)))
    systems = fg.lens_kernels(lens, degree=1, wavelengths=1, rims=False)
    sources = generate(systems)
    for _, text in sources.files:
        assert "std::system" not in text and "PWNED" not in text
    module = fg.build(sources)
    assert len(module.kernels) == len(systems)
    assert not marker.exists()


def test_fx_file_name_never_reaches_generated_code(tmp_path):
    marker = tmp_path / "PWNED2"
    folder = tmp_path / 'evil\n#include <cstdlib>\n//'
    folder.mkdir()
    path = folder / "lens.fx"
    path.write_text("65.22 9.6 N-SSK8 1.6172 60.59 20\n-62.03 4.2 N-SF10 1.7283 28.53 20\n"
                    "-1240.67 110 air 20\n")
    lens = fg.load_lens(str(path))
    sources = generate(fg.lens_kernels(lens, degree=1, wavelengths=1, rims=False))
    assert not any("evil" in text or "cstdlib" in text for _, text in sources.files)
    assert not marker.exists()


@pytest.mark.parametrize("inputs,outputs", [
    (("a", 'b", "c'), ("o",)),
    (("a", "b"), ('o", "extra',)),
    (("a", 'b");\nstatic int q = std::system("id");//'), ("o",)),
    (("a", "b$"), ("o",)),
    (("a", "b"), ("o\n",)),
])
def test_system_names_must_be_identifiers(inputs, outputs):
    system = fg.PolySystem.from_terms(inputs, {outputs[0]: [(1.0, (1, 0))]})
    with pytest.raises(OptionError, match=r"\[A-Za-z_\]"):
        generate({"k": system})


@pytest.mark.parametrize("name", ["k$", "k\n", "k;x", "", "9k", "k" * 65, "ké"])
def test_kernel_names_must_be_identifiers(name):
    system = fg.PolySystem.from_terms(("a",), {"o": [(1.0, (1,))]})
    with pytest.raises(OptionError, match="kernel name"):
        generate({name: system})


def test_wavelengths_and_paths_share_units(doublet):
    systems = fg.lens_kernels(doublet, degree=3, wavelengths=12)
    sources = generate(systems)
    # every path of the doublet has the same degree-3 structure: one unit for 48 kernels
    assert len(sources.units) == 1 and len(sources.kernels) == 48
    module = fg.build(sources)
    assert module.unit_count == 1
    x = np.random.default_rng(3).uniform(-0.2, 0.2, (64, 4))
    for name in ("p_w00", "g2_0_w11"):
        want = systems[name].evaluate(x)
        np.testing.assert_allclose(module.evaluate(name, x), want, rtol=2e-5, atol=1e-4)


def test_coefficient_change_keeps_units_and_recompiles_only_the_registry(doublet):
    system = fg.ghost_system(doublet, (2, 0), 3)
    scaled = system.with_terms(system.exponents, [2.0 * c for c in system.coefficients], "x2")
    a, b = generate({"k": system}), generate({"k": scaled})
    units_a = {n: t for n, t in a.files if n != "registry.cpp"}
    units_b = {n: t for n, t in b.files if n != "registry.cpp"}
    assert units_a == units_b and a.text("registry.cpp") != b.text("registry.cpp")


def test_float32_range_is_checked():
    huge = fg.PolySystem.from_terms(("a",), {"o": [(1e39, (0,)), (1.0, (1,))]})
    with pytest.raises(OptionError, match="exceeds the largest float32"):
        generate({"k": huge}, dtype="float32")
    generate({"k": huge}, dtype="float64")  # fine in double precision
    steep = fg.PolySystem.from_terms(("a",), {"o": [(1e-30, (9,))]})
    with pytest.warns(RangeWarning, match="overflows float32"):
        generate({"k": steep}, dtype="float32", input_bounds=[1e5])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        generate({"k": steep}, dtype="float64", input_bounds=[1e5])
