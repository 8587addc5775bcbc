"""Cross-target evidence (flaregen.bench.targets): kernels compiled for other CPUs, counted
and run through llvm-mca."""

from __future__ import annotations

import shutil

import pytest

from flaregen.bench.kernels import brightest_ghost
from flaregen.bench.targets import target_rows
from flaregen.codegen import lower
from flaregen.errors import OptionError
from flaregen.lens import load_lens
from flaregen.poly.transfer import ghost_system


@pytest.mark.skipif(shutil.which("llvm-mca") is None, reason="llvm-mca not installed")
def test_blocks_hold_the_cost_models_fmas_and_respect_two_fma_pipes(compiler):
    rows = target_rows(degrees=(3,), forms=("horner", "invariant"),
                       targets=("skylake-avx512", "znver2"))
    lens = load_lens("doublet")
    system = ghost_system(lens, brightest_ghost(lens), 3)
    assert len(rows) == 4
    for r in rows:
        cost = lower(system, r.form).cost
        assert r.lanes == (16 if r.target == "skylake-avx512" else 8)
        assert r.fmas == cost.fmas  # one block: every FMA of the lowering, vectorised once
        assert r.instructions >= cost.fmas + cost.muls
        # two FMA pipes of `lanes` floats: no model can beat fmas / (2 lanes) per ray
        assert r.cycles_per_ray >= cost.fmas / (2 * r.lanes)
    assert {r.form: r.fmas for r in rows if r.target == "znver2"} == {"horner": 44,
                                                                       "invariant": 19}


def test_an_unknown_target_is_refused():
    with pytest.raises(OptionError, match="unknown target 'pentium'; accepted: skylake"):
        target_rows(degrees=(3,), targets=("pentium",))
