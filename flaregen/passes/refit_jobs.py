"""Refits of a lens's paths: cached by content, run in parallel over paths.

Takes :class:`RefitJob` records (the kernels of one path, with one structure, and the refit
specs to apply) and gives their refitted systems. :class:`RefitRunner` looks each job up in
the cache first (a blob of the :class:`~flaregen.store.Store`, ``refits/<key>.json``: the key
hashes the lens's optical content, the path, the systems' structure, coefficients and
normalisation, the specs (sample count), the seed and the source of the refit, sampling and
tracing code; the entry is verified against its sha256, and a damaged one is quarantined and
recomputed), then runs the misses in a pool of worker processes (``workers``, default 2;
``forkserver`` processes, so that no lock or file descriptor of the caller is inherited). A
job's result depends only on the job (each has its own seed), so results are identical
whatever the number of workers. If the pool cannot start or breaks, the remaining jobs run
in this process.

A path baked at several wavelengths gets one joint refit
(:func:`~flaregen.passes.refit.refit_wavelengths`, coefficients polynomial in wavelength,
``JOINT_SAMPLES_FACTOR`` x the spec's samples in all) instead of one refit per wavelength.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import hashlib
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CacheError, CacheWarning, OptionError
from ..poly.system import PolySystem
from ..store import Store
from ..workers import main_hidden, process_pool, stop_pool, worker_count
from .refit import SPECTRAL_DEGREE, refit, refit_wavelengths
from .registry import parse_pass

__all__ = ["JOINT_SAMPLES_FACTOR", "RefitJob", "RefitRunner", "refit_key", "run_job"]

JOINT_SAMPLES_FACTOR = 1.5  # a joint refit of n wavelengths draws 1.5x one refit's rays, not n x
_FORMAT = 1
_CODE = ("passes/refit.py", "passes/refit_jobs.py", "domain.py", "trace.py", "raymath.py",
         "lens/glass.py", "path.py", "outputs.py")


@dataclass(frozen=True)
class RefitJob:
    """The kernels of one path (``names`` -> ``systems``, one structure) and the refit
    pass specs (``refit`` or ``refit:N``) to apply to them, in order."""

    names: tuple[str, ...]
    systems: tuple[PolySystem, ...]
    specs: tuple[str, ...]
    seed: int = 0


def _joint(job: RefitJob) -> bool:
    first = job.systems[0]
    return len(job.systems) > 1 and "lambda" not in first.inputs


def run_job(job: RefitJob) -> tuple[PolySystem, ...]:
    """The refitted systems of ``job`` (pure: the same job gives the same result)."""
    systems = list(job.systems)
    for spec in job.specs:
        parsed = parse_pass(spec)
        if parsed.name != "refit":
            raise OptionError(f"a refit job takes refit passes only, got {spec!r}")
        samples = dict(parsed.options).get("samples", 20000)
        if _joint(job):
            systems = refit_wavelengths(systems, samples=round(JOINT_SAMPLES_FACTOR * samples),
                                        seed=job.seed)
        else:
            systems = [refit(s, samples=samples, seed=job.seed) for s in systems]
    return tuple(systems)


@functools.lru_cache(maxsize=1)
def _code_digest() -> str:
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for rel in _CODE:
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    return h.hexdigest()


def _array_digest(h, arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())


def refit_key(job: RefitJob) -> str:
    """The content address of ``job``'s result (see the module docstring)."""
    from ..lens.identity import optical_key

    lenses = {id(s.info.lens): s.info.lens for s in job.systems}
    if len(lenses) != 1 or None in lenses.values():
        raise OptionError("a refit job's systems must all name one lens")
    h = hashlib.sha256()
    head = {"format": _FORMAT, "code": _code_digest(),
            "optics": optical_key(next(iter(lenses.values()))), "specs": list(job.specs),
            "seed": job.seed, "joint": _joint(job), "spectral_degree": SPECTRAL_DEGREE,
            "factor": JOINT_SAMPLES_FACTOR}
    h.update(json.dumps(head, sort_keys=True).encode())
    for s in job.systems:
        h.update(json.dumps({"ghost": s.info.ghost, "wavelength": s.info.wavelength_nm,
                             "inputs": s.inputs, "outputs": s.outputs,
                             "roles": [repr(r) for r in s.roles],
                             "offset": list(s.input_offset), "scale": list(s.input_scale)},
                            default=repr).encode())
        _array_digest(h, s.exponents)
        _array_digest(h, s.coefficients)
    return h.hexdigest()


def _encode(systems: Sequence[PolySystem], originals: Sequence[PolySystem]) -> bytes:
    entries = []
    for new, old in zip(systems, originals, strict=True):
        added = new.info.passes[len(old.info.passes):]
        notes = [[k, v] for k, v in new.info.notes[len(old.info.notes):]]
        entries.append({"coefficients": [c.tolist() for c in new.coefficients],
                        "offset": list(new.input_offset), "scale": list(new.input_scale),
                        "passes": list(added), "notes": notes})
    return json.dumps({"format": _FORMAT, "systems": entries}).encode()


def _decode(data: bytes, originals: Sequence[PolySystem]) -> tuple[PolySystem, ...] | None:
    """The cached systems, or None if the entry does not fit the job (its key collides with
    nothing in practice; this guards against a file of another format)."""
    try:
        record = json.loads(data)
        entries = record["systems"]
        if record.get("format") != _FORMAT or len(entries) != len(originals):
            return None
        out = []
        for entry, old in zip(entries, originals, strict=True):
            coefs = [np.array(c, dtype=np.float64) for c in entry["coefficients"]]
            if [len(c) for c in coefs] != list(old.terms_per_output):
                return None
            notes = {k: tuple(v) if isinstance(v, list) else v for k, v in entry["notes"]}
            system = old
            for i, description in enumerate(entry["passes"]):
                last = i == len(entry["passes"]) - 1
                system = system.with_terms(
                    old.exponents, coefs, description,
                    input_offset=tuple(entry["offset"]), input_scale=tuple(entry["scale"]),
                    notes=notes if last else {})
            out.append(system)
        return tuple(out)
    except (ValueError, KeyError, TypeError):
        return None


class RefitRunner:
    """``with RefitRunner(cache_dir, workers) as runner: f = runner.submit(job);
    f.result()``: cached lookups, then parallel refits (see the module docstring).
    ``cache_dir=False`` disables the cache. ``stats`` counts hits, misses and jobs run in
    this process."""

    def __init__(self, cache_dir=None, workers: int | None = None):
        self.workers = worker_count(workers)
        self.cache = None
        if cache_dir is not False:
            try:
                self.cache = Store(cache_dir)
            except CacheError as exc:  # refitting still works, it just is not remembered
                warnings.warn(f"refits are not cached: {exc}", CacheWarning, stacklevel=3)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._broken = self.workers == 1
        self.stats = {"hits": 0, "misses": 0, "local": 0}

    def __enter__(self) -> RefitRunner:
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            if exc[0] is None:
                self._pool.shutdown(wait=True)
            else:  # an interrupt or an error: the running refits are not waited for
                stop_pool(self._pool)
            self._pool = None

    def submit(self, job: RefitJob) -> Pending:
        """Start ``job`` (or find it in the cache); ``.result()`` gives its systems."""
        key = refit_key(job) if self.cache is not None else None
        if key is not None:
            data = self.cache.get("refits", key)
            found = None if data is None else _decode(data, job.systems)
            if found is not None:
                self.stats["hits"] += 1
                return Pending(self, job, None, _done(found))
        self.stats["misses"] += 1
        return Pending(self, job, key, self._run(job))

    def _run(self, job: RefitJob) -> cf.Future:
        pool = self._pool_or_none()
        if pool is not None:
            try:
                with main_hidden():  # workers start here, without re-running __main__
                    return pool.submit(run_job, job)
            except (cf.BrokenExecutor, RuntimeError, OSError) as exc:
                self._give_up(exc)
        return self._local(job)

    def _local(self, job: RefitJob) -> cf.Future:
        self.stats["local"] += 1
        future: cf.Future = cf.Future()
        try:
            future.set_result(run_job(job))
        except Exception as exc:  # handed to the caller through the future
            future.set_exception(exc)
        return future

    def _pool_or_none(self) -> cf.ProcessPoolExecutor | None:
        if self._pool is None and not self._broken:
            try:
                self._pool = process_pool(self.workers)
            except (OSError, ValueError, RuntimeError, ImportError) as exc:
                self._give_up(exc)
        return self._pool

    def _give_up(self, exc: BaseException) -> None:
        if not self._broken:
            warnings.warn(f"refit worker processes unavailable ({type(exc).__name__}: {exc}); "
                          "refitting in this process", CacheWarning, stacklevel=4)
        self._broken = True
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


def _done(value) -> cf.Future:
    future: cf.Future = cf.Future()
    future.set_result(value)
    return future


class Pending:
    """A submitted refit job: ``result()`` waits for it (rerunning it in this process if
    the pool broke) and stores a computed result in the cache."""

    def __init__(self, runner: RefitRunner, job: RefitJob, key: str | None,
                 future: cf.Future):
        self._runner, self._key, self._future = runner, key, future
        self.job = job

    def result(self) -> tuple[PolySystem, ...]:
        try:
            systems = self._future.result()
        except cf.process.BrokenProcessPool as exc:
            self._runner._give_up(exc)
            systems = self._runner._local(self.job).result()
        if self._key is not None:
            self._runner.cache.put("refits", self._key, _encode(systems, self.job.systems))
            self._key = None
        return systems
