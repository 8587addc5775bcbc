"""Seeded fuzz test of the lens readers: mutants of the bundled lenses and the test .fx files.

Every mutant must either load, and then trace and give paraxial figures without exception
(finite numbers, or rays marked invalid), or raise a FlaregenError. Any other exception, or
a mutant that takes longer than its time budget, fails the test with the mutant printed.
"""

from __future__ import annotations

import contextlib
import math
import random
import re
import signal
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import flaregen as fg
from flaregen.errors import FlaregenError
from flaregen.lens import paraxial
from flaregen.lens.glass import show_value

from .conftest import DATA
from .fuzz.mutate import line_op, replace_match

SEED = 20261215
BUDGET_S = 20.0         # a mutant that takes longer hangs (loading one takes milliseconds)
LIBRARY = Path(fg.__file__).parent / "lens" / "library"

EXTREMES = ["0", "-0", "0.0", "1e300", "-1e300", "1e-300", "-1e-300", "nan", "inf", "-inf",
            "1e999", "99999999999999999999999999999999999999", "-1", "1", "3.0", "120",
            "-40", "0.8146", "true", '"x"', '"inf"', '"nan"', "[1]", "{}", "{n = \"x\"}",
            '{nd = 1.5, vd = 60}', '"N-BK7"', '"air"', "1979-05-27", "[]", '""']
FX_EXTREMES = ["0", "-0", "1e300", "-1e-300", "nan", "inf", "1e999", "x", "-40", "1/2/3",
               "iris", "air", "cx_glass", "#!aspheric=1", "999999999999999999999999999999",
               "3.5", "0.0001", "-1e300"]
_NUMBER = re.compile(rb"(?<![\w.])[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
_STRING = re.compile(rb'"[^"\n]*"')


class _Hang(Exception):
    pass


def _seeds() -> list[tuple[str, bytes]]:
    seeds = [(".toml", p.read_bytes()) for p in sorted(LIBRARY.glob("*.toml"))]
    seeds += [(".fx", p.read_bytes()) for p in sorted(DATA.glob("*.fx"))]
    assert len(seeds) >= 6
    return seeds


def _nest(rng: random.Random, text: bytes, fx: bool) -> bytes:
    depth = rng.choice([10, 100, 1000, 3000])
    value = (b"[" * depth + b"1" + b"]" * depth) if not fx else b"(" * depth
    return replace_match(rng, text, _NUMBER, [value.decode()])


def _mutate(rng: random.Random, text: bytes, fx: bool) -> bytes:
    """One random mutation of ``text`` (see the module docstring for the kinds)."""
    kind = rng.randrange(9)
    if kind == 0:
        return line_op(rng, text)
    if kind in (1, 2, 3):
        return replace_match(rng, text, _NUMBER, FX_EXTREMES if fx else EXTREMES)
    if kind == 4:
        return replace_match(rng, text, _STRING if not fx else re.compile(rb"[A-Za-z][\w-]*"),
                        EXTREMES if not fx else FX_EXTREMES)
    if kind == 5:
        return text[:rng.randrange(len(text) + 1)]
    if kind == 6:
        at = rng.randrange(len(text) + 1)
        return text[:at] + rng.randbytes(rng.randrange(1, 8)) + text[at:]
    if kind == 7:
        return _nest(rng, text, fx)
    # swap a value's type: quote a number, or unquote a string
    if rng.random() < 0.5:
        return replace_match(rng, text, _NUMBER, ['"12.5"'])
    return text.replace(b'"', b"", 2)


def _check_loaded(lens) -> None:
    """A loaded lens traces and gives paraxial figures: finite numbers or invalid rays."""
    assert math.isfinite(lens.sensor_z) and math.isfinite(lens.entrance_radius)
    assert 0.0 < lens.field_sine < 1.0
    r, s = lens.entrance_radius, lens.field_sine
    rays = np.array([[0.0, 0.0, 0.0, 0.0], [0.5 * r, 0.0, 0.0, 0.0],
                     [0.0, 0.9 * r, 0.0, 0.5 * s], [-0.7 * r, 0.3 * r, 0.9 * s, 0.0]])
    result = fg.trace(lens, rays, 550.0, return_hits=True)
    assert np.isfinite(result.rays[result.valid]).all()
    # light travels +z, so the hits of a valid ray on a possible lens follow in z
    z = np.stack([hit[result.valid, 2] for hit in result.hits], axis=1)
    assert (np.diff(z, axis=1) >= -1e-9 * (1.0 + np.abs(z[:, 1:]))).all(), z
    curv = [x.curvature for x in lens.surfaces]
    thick = [x.thickness for x in lens.surfaces]
    n = lens.indices(550.0)
    assert np.isfinite(paraxial.primary_matrix(curv, thick, n)).all()
    efl, _ = paraxial.efl_and_bfl(curv, thick, n)
    assert not math.isnan(efl)
    assert not math.isnan(paraxial.image_distance(curv, thick, n, lens.object_distance))


@contextlib.contextmanager
def _watchdog(seconds: float):
    """Raise _Hang in the main thread after ``seconds`` (where SIGALRM exists)."""
    if not hasattr(signal, "setitimer"):
        yield
        return

    def on_alarm(signum, frame):
        raise _Hang

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def _run(path: Path, lenient: bool) -> str:
    """'loaded' or 'rejected'; raises anything else (a traceback or a hang)."""
    try:
        lens = fg.load_lens(path, lenient=lenient)
    except FlaregenError:
        return "rejected"
    _check_loaded(lens)
    return "loaded"


@pytest.mark.parametrize("mutants", [600, pytest.param(3000, marks=pytest.mark.slow)])
def test_lens_file_fuzz(tmp_path, mutants):
    rng = random.Random(SEED + mutants)
    seeds = _seeds()
    counts = {"loaded": 0, "rejected": 0}
    failures = []
    start = time.perf_counter()
    done = 0
    for k in range(mutants):
        suffix, text = seeds[k % len(seeds)]
        fx = suffix == ".fx"
        for _ in range(rng.choice([1, 1, 2, 3])):
            text = _mutate(rng, text, fx)
        path = tmp_path / f"mutant{k % 8}{suffix}"
        path.write_bytes(text)
        try:
            with warnings.catch_warnings(), _watchdog(BUDGET_S):
                warnings.simplefilter("ignore")
                counts[_run(path, lenient=k % 4 == 3)] += 1
        except _Hang:
            failures.append(f"mutant {k} ({suffix}) took more than {BUDGET_S} s")
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            failures.append(f"mutant {k} ({suffix}): {type(exc).__name__}: {exc}")
        if failures:
            shown = text[:3000].decode("utf-8", "replace")
            raise AssertionError(f"{failures[0]}\n--- mutant ---\n{shown}")
        done += 1
    elapsed = time.perf_counter() - start
    print(f"lens fuzz: {done} mutants, {counts['loaded']} loaded, "
          f"{counts['rejected']} rejected, {elapsed:.1f} s")
    assert sum(counts.values()) == done == mutants
    assert counts["loaded"] >= done // 10 and counts["rejected"] >= done // 2, counts


PY_VALUES = [0, -0.0, 1e300, -1e-300, math.nan, math.inf, -math.inf, 10**400, 10**5000, True,
             None, "x", "inf", "", [], {}, [1, 2], {"n": 1}, (1,), b"1", 1j, 1e-7, 0.8146,
             {"nd": 1.5, "vd": -40}, {"nd": 2.9, "vd": 5.0}, "N-BK7", "air", 1 << 62]


def _leaves(node, path=()):
    """Every (path, value) of the nested dicts and lists of a spec."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        if isinstance(value, dict | list):
            yield from _leaves(value, (*path, key))
        yield (*path, key), value


def _set(node, path, value):
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def test_lens_dict_fuzz():
    """lens_from_dict on specs with random leaves replaced by extreme Python values."""
    import copy
    import tomllib

    rng = random.Random(SEED + 1)
    specs = [tomllib.loads(p.read_text("utf-8")) for p in sorted(LIBRARY.glob("*.toml"))]
    counts = {"loaded": 0, "rejected": 0}
    for k in range(2000):
        spec = copy.deepcopy(specs[k % len(specs)])
        changes = []
        for _ in range(rng.choice([1, 1, 2])):
            path, _ = rng.choice(list(_leaves(spec)))
            value = rng.choice(PY_VALUES)
            changes.append((path, show_value(value)))
            _set(spec, path, copy.deepcopy(value))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                lens = fg.lens.lens_from_dict(spec, "fuzz.toml", lenient=k % 2 == 1)
        except FlaregenError:
            counts["rejected"] += 1
            continue
        except Exception as exc:
            raise AssertionError(f"mutant {k} of {show_value(spec.get('name'))}, changes "
                                 f"{changes}: {type(exc).__name__}: {exc}") from exc
        _check_loaded(lens)
        counts["loaded"] += 1
    assert counts["loaded"] >= 50 and counts["rejected"] >= 1000, counts
