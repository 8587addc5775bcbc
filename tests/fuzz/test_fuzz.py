"""The fuzz harness as tests: every reader (lens TOML, .fx, .zmx, lens database JSON, shot
TOML, PNG, EXR) and every numeric CLI option, each case in a child under a memory limit and a
timeout; no case may end in a traceback, a wrong result, a hang, a crash or more than 1 GiB
of resident memory. The fast tier runs 40 cases per kind (320), the slow tier 1250 (10 000)
with the cheap commands run to the end."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from .cases import KINDS, numeric_options
from .runner import REPO, plan, run_fuzz

SEED = 29


def _check(report, per_kind: int) -> None:
    print(report.table())
    assert not report.failures, report.table()
    assert report.total() == per_kind * len(KINDS)
    for kind, counter in report.counts.items():  # both outcomes are reached for each kind
        assert counter["ok"] >= 1 and counter["rejected"] >= per_kind // 4, (kind, counter)


def test_every_numeric_option_is_fuzzed():
    flags = {(command, flag) for command, _, flag, _ in numeric_options()}
    for expected in [("accuracy", "--samples"), ("accuracy", "--seed"), ("bench", "--rays"),
                     ("bench", "--repeats"), ("bench", "--threads"), ("render", "--samples"),
                     ("render", "--width"), ("bench-sequence", "--width"),
                     ("cache", "--older-than"), ("ghosts", "--wavelength")]:
        assert expected in flags, expected


def test_a_child_reads_its_own_peak_memory_not_its_parents():
    """The resident-memory check of a case: a child spawned by a large process (a pytest
    worker that grew) starts small, and its reading grows with what it allocates."""
    grown = np.ones(400 << 17)  # 400 MiB resident in this process
    grown[::512] = 2.0
    code = ("import numpy as np; from tests.fuzz.runner import _peak_resident_bytes as peak; "
            "a = peak(); b = np.ones(200 << 17); b[::512] = 2; print(a >> 20, peak() >> 20)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, timeout=60, check=True).stdout.split()
    before, after = map(int, out)
    assert before < 300 and after - before > 150, (before, after, grown.nbytes >> 20)


def test_fuzz_fast_tier():
    _check(run_fuzz(plan(40), SEED, timeout=60.0), 40)


@pytest.mark.slow
def test_fuzz_ten_thousand_cases():
    _check(run_fuzz(plan(1250), SEED + 1, timeout=60.0, run_commands=True), 1250)
