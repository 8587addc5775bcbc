"""The ``auto`` form: per kernel the fastest of the candidate forms, measured once and cached.

Takes ``{kernel name: system}`` and a dtype; :func:`choose_forms` returns a
:class:`FormChoice`: the form of every kernel and what was measured. Kernels whose candidate
units are the same (the wavelengths of a path, the paths of one structure) make one *group*,
timed once on its first kernel: a small module holds every candidate unit of the groups the
cache does not know (they are compiled into the object cache, where the final build finds the
winners), each candidate runs on :data:`RAYS` rays of the kernel's domain in :data:`ROUNDS`
interleaved rounds (:mod:`flaregen.rounds`), and the lowest median wins (a tie: the earlier
of :data:`CANDIDATES`); a group with one candidate (no output in the invariants) takes it
untimed. A group's result and timings are stored in the build cache
(``forms/``) under a key of its candidate units, the compiler, the flags, the CPU and the
code generator's own source, so a warm build times nothing.

Timings are measurements: two cold builds on a busy machine may pick different forms where
candidates are close. Every form evaluates the same polynomials, so the kernels differ by
float rounding only (the invariant form: within its dtype's rounding by construction).
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..codegen.units import structure_key
from ..errors import OptionError
from ..resources import runtime_dir, templates_dir
from ..rounds import interleaved
from .cache import Cache
from .compiler import find_compiler, requested_flags

__all__ = ["AUTO", "CANDIDATES", "FormChoice", "candidate_forms", "choose_forms",
           "domain_rays", "resolve_forms", "timed_groups"]

AUTO = "auto"
# ``shared`` and ``monomial`` ran 4-8x slower than ``horner`` on every structure of the default
# render (degree 5) and their units compile 2x slower: not candidates.
CANDIDATES = ("horner", "invariant")
RAYS = 4096   # a few thousand rays: 20-200 us per run, ~10 ms per group
ROUNDS = 15
_FORMAT = 1
_timed = [0]
_timed_lock = threading.Lock()


@dataclass(frozen=True)
class FormChoice:
    """``forms``: kernel name -> form; ``timings``: per group (its first kernel's name) the
    median ns per ray of each candidate; ``measured``: groups timed by this call (0: every
    choice came from the cache); ``seconds``: the time the choice took."""

    forms: dict[str, str]
    timings: dict[str, dict[str, float]]
    measured: int
    seconds: float

    def counts(self) -> dict[str, int]:
        """Kernels per chosen form, most used first."""
        tally: dict[str, int] = {}
        for form in self.forms.values():
            tally[form] = tally.get(form, 0) + 1
        return dict(sorted(tally.items(), key=lambda kv: (-kv[1], kv[0])))

    def describe(self) -> str:
        """One line: kernels per form and whether anything was timed."""
        forms = ", ".join(f"{form} {n}" for form, n in self.counts().items())
        if self.measured:
            how = f"timed {_plural(self.measured, 'structure')} in {self.seconds:.2f} s"
        elif self.timings:
            how = "timings from the cache"
        else:
            how = "one candidate each"
        return f"auto: {forms} ({how})"


def timed_groups() -> int:
    """How many kernel groups this process has timed to choose their form."""
    with _timed_lock:
        return _timed[0]


def candidate_forms(system, dtype: str) -> dict[str, str]:
    """The candidates of ``system``: form -> unit name. ``invariant`` only where its layout
    evaluates some output in the invariants (else it is the Horner code)."""
    units = {}
    for form in CANDIDATES:
        name, _, plan = structure_key(system, form, dtype)
        if form == "invariant" and (plan is None or not plan.groups):
            continue
        units[form] = name
    return units


def resolve_forms(systems: Mapping, form: str, dtype: str, *, cache_dir=None,
                  say=None) -> tuple[str | dict[str, str], FormChoice | None]:
    """``form`` itself, or for ``auto`` the chosen form per kernel (and the choice)."""
    if form != AUTO:
        return form, None
    choice = choose_forms(systems, dtype, cache_dir=cache_dir, say=say)
    return choice.forms, choice


def choose_forms(systems: Mapping, dtype: str = "float32", *, cache_dir=None,
                 say=None) -> FormChoice:
    """The fastest candidate form of every kernel of ``systems`` (see the module docstring);
    ``say(text)`` hears of a measurement."""
    from ..codegen import generate
    from . import build

    start = time.perf_counter()
    if not systems:
        raise OptionError("choosing forms needs at least one system")
    groups: dict[tuple, list[str]] = {}
    for name, system in systems.items():
        groups.setdefault(tuple(candidate_forms(system, dtype).items()), []).append(name)
    cache = Cache(cache_dir)
    base = _base_key(dtype)
    keys = {units: _group_key(base, units) for units in groups}
    records = {units: _load(cache, keys[units]) if len(units) > 1 else {
        "form": units[0][0], "ns_per_ray": {}} for units in groups}
    missing = [units for units in groups if records[units] is None]
    if missing:
        if say is not None:
            say(f"timing {_plural(len(missing), 'structure')} in {len(CANDIDATES)} forms")
        named = {f"c{i}_{form}": systems[groups[units][0]]
                 for i, units in enumerate(missing) for form, _ in units}
        module = build(generate(named, form={n: n.split("_", 1)[1] for n in named},
                                dtype=dtype), cache_dir=cache_dir)
        for i, units in enumerate(missing):
            records[units] = _measure(module, f"c{i}", systems[groups[units][0]], units)
            _store(cache, keys[units], records[units])
    forms = {name: records[units]["form"] for units, names in groups.items()
             for name in names}
    timings = {names[0]: dict(records[units]["ns_per_ray"]) for units, names in groups.items()
               if len(units) > 1}
    return FormChoice(forms, timings, len(missing), time.perf_counter() - start)


def _measure(module, prefix: str, system, units: tuple) -> dict:
    """Time the candidates of one group in interleaved rounds; the record to cache."""
    x = domain_rays(system, RAYS)
    native, runs = module.native, {}
    for form, _ in units:
        info = module.kernel(f"{prefix}_{form}")
        soa = np.ascontiguousarray(x.T, dtype=info.numpy_dtype)
        out = np.empty((info.n_outputs, len(x)), dtype=info.numpy_dtype)
        runs[form] = (lambda i=info.index, s=soa, o=out:
                      native.time_batch(i, s, o, 1, 1)[0])
    spreads = interleaved(runs, ROUNDS)
    order = [form for form, _ in units]
    best = min(order, key=lambda f: (spreads[f].median, order.index(f)))
    with _timed_lock:
        _timed[0] += 1
    return {"format": _FORMAT, "form": best, "units": dict(units), "rays": RAYS,
            "rounds": ROUNDS, "ns_per_ray": {f: spreads[f].median for f in order},
            "quartiles": {f: [spreads[f].q1, spreads[f].q3] for f in order}}


def domain_rays(system, n: int, seed: int = 0) -> np.ndarray:
    """``n`` rays (N, n_inputs) over ``system``'s domain: its lens's domain for the ray inputs
    (x, y, dx, dy first), a piecewise system's grid box, else its normalisation box."""
    from ..domain import sample_domain
    from ..lens.model import Lens

    rng = np.random.default_rng(seed)
    pieces = getattr(system, "pieces", None)
    first = pieces[0] if pieces else system
    lens, n_in = first.info.lens, system.n_inputs
    if isinstance(lens, Lens) and tuple(system.inputs[:4]) == ("x", "y", "dx", "dy"):
        rays = sample_domain(lens, n, rng, spectral="lambda" in system.inputs)
        return rays[:, :n_in] if rays.shape[1] >= n_in else np.hstack(
            [rays, rng.uniform(-1.0, 1.0, (n, n_in - rays.shape[1]))])
    if pieces:
        return rng.uniform(system.lo, system.hi, (n, n_in))
    offset, scale = np.asarray(first.input_offset), np.asarray(first.input_scale)
    return offset + scale * rng.uniform(-1.0, 1.0, (n, n_in))


def _group_key(base: str, units: tuple) -> str:
    return hashlib.sha256(json.dumps([base, list(units)]).encode()).hexdigest()[:40]


@functools.cache
def _base_key(dtype: str) -> str:
    """What every choice depends on besides its units: the compiler, the flags, the CPU and
    the text of the code generator, templates and kernel headers."""
    compiler = find_compiler()
    h = hashlib.sha256(json.dumps([_FORMAT, dtype, compiler.version, list(compiler.argv),
                                   list(requested_flags(None).flags), _cpu()]).encode())
    package = Path(__file__).resolve().parent.parent
    for folder, pattern in ((package / "codegen", "*.py"), (templates_dir(), "*.j2"),
                            (runtime_dir(), "flaregen_kernel*.h")):
        for path in sorted(folder.glob(pattern)):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _load(cache: Cache, key: str) -> dict | None:
    data = cache.get("forms", key)
    if data is None:
        return None
    try:
        record = json.loads(data)
    except ValueError:
        return None
    ok = (isinstance(record, dict) and record.get("format") == _FORMAT
          and record.get("form") in CANDIDATES)
    return record if ok else None


def _store(cache: Cache, key: str, record: dict) -> None:
    cache.put("forms", key, json.dumps(record, sort_keys=True).encode())


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"
