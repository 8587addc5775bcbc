"""Worker processes of the builds' fits: results in order, the same as in this process."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from flaregen.errors import OptionError
from flaregen.fitting.perlight import per_light_kernels
from flaregen.kernels import kernel_name
from flaregen.workers import ordered_map, worker_count


def test_ordered_map_gives_results_in_order():
    assert list(ordered_map(math.factorial, range(7), 2)) == [1, 1, 2, 6, 24, 120, 720]


def test_ordered_map_raises_at_the_failing_item():
    found = ordered_map(math.sqrt, [4.0, 9.0, -1.0], 2)
    assert next(found) == 2.0 and next(found) == 3.0
    with pytest.raises(ValueError):
        next(found)


@pytest.mark.parametrize("bad", [0, -2, True, 1.5])
def test_worker_count_refuses_what_is_not_a_positive_integer(bad):
    with pytest.raises(OptionError, match="positive integer"):
        worker_count(bad)


def test_per_light_kernels_are_the_same_in_workers(doublet):
    paths, wls = [None, (2, 0)], [480.0, 600.0]
    light = np.array([0.05, 0.03])
    here = per_light_kernels(doublet, light, paths, wls, 0.1, workers=1)
    there = per_light_kernels(doublet, light, paths, wls, 0.1, workers=2)
    assert sorted(here) == sorted(there) == sorted(kernel_name(p, k) for p in paths
                                                    for k in range(2))
    for name, system in here.items():
        for a, b in zip(system.coefficients, there[name].coefficients, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_ctrl_c_during_per_light_fits_stops_every_process(tmp_path):
    """Ctrl-C reaches the whole process group (as from a terminal): the command says it was
    interrupted, once, without a traceback, and no worker outlives it."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "FLAREGEN_CACHE": str(tmp_path / "cache"),
           "FLAREGEN_REFIT_WORKERS": "2"}
    args = [sys.executable, "-m", "flaregen.cli", "generate", "double-gauss", "--fit-light",
            "6,3", "--quiet", "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(args, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(8.0)  # the workers are fitting by now
    assert proc.poll() is None, proc.stderr.read()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    text = err.decode()
    assert proc.returncode == 130, text
    assert "Traceback" not in text and text.count("interrupted") == 1, text
    deadline = time.monotonic() + 10
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _group_alive(proc.pid)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True
