"""Build cache hardening: damaged entries heal, bad caches and stuck locks give clear errors,
compilers die with their build, and ``flaregen cache info|clean``.

Real modules are built from one-term systems into the session cache; corruption is done to
the real cached files. A module whose ``.so`` is damaged is only ever loaded by worker
processes (a process keeps its first mapping of a path). Fake compilers are small Python
scripts that answer ``--version`` and sleep. Skipped when no C++ compiler is found.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import flaregen
from flaregen.build import build, build_recipe
from flaregen.build.cache import MANIFEST, Cache
from flaregen.build.compiler import find_compiler
from flaregen.cli import main
from flaregen.codegen import generate
from flaregen.codegen.sources import GeneratedSources
from flaregen.errors import (
    CacheError,
    CacheWarning,
    CompilationError,
    CompilerNotFoundError,
    OptionError,
)

try:
    find_compiler()
except CompilerNotFoundError as exc:
    pytest.skip(f"no C++ compiler: {exc}", allow_module_level=True)

REPO = Path(__file__).resolve().parent.parent
X = np.linspace(-1.5, 1.5, 7)[:, None]

WORKER = """
import json, sys, warnings
import numpy as np
import flaregen
coef, cache = float(sys.argv[1]), sys.argv[2]
system = flaregen.PolySystem.from_terms(["a"], {"o": [(coef, (1,))]})
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    module = flaregen.compile({"k": system}, cache_dir=cache)
X = np.linspace(-1.5, 1.5, 7)[:, None]
error = float(np.max(np.abs(module.evaluate("k", X) - system.evaluate(X))))
print(json.dumps({"key": module.key, "path": str(module.path), "from_cache": module.from_cache,
                  "error": error, "warnings": [str(w.message) for w in caught]}))
"""

FAKE_CXX = """
import os, sys, time
if "--version" in sys.argv:
    print("fake c++ 1.0 MARKER")
elif "-" not in sys.argv:  # not the flag probe, which reads stdin
    open(os.path.join(os.environ["FGT_STARTED"], str(os.getpid())), "w").close()
    time.sleep(120)
"""


def system(coef: float) -> flaregen.PolySystem:
    return flaregen.PolySystem.from_terms(["a"], {"o": [(coef, (1,))]})


def assert_evaluates(module, coef: float) -> None:
    np.testing.assert_allclose(module.evaluate("k", X), system(coef).evaluate(X), rtol=1e-6)


def env_with_repo(**extra: str) -> dict:
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    return dict(os.environ, PYTHONPATH=path, **extra)


def default_sigint() -> None:
    """In a child: Ctrl-C's default action, whatever the parent ignores (a shell's
    background job ignores SIGINT, and Python then installs no KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_worker(coef: float, cache_root: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", WORKER, str(coef), str(cache_root)],
                            env=env_with_repo(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish_worker(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def run_worker(coef: float, cache_root: Path) -> dict:
    return finish_worker(start_worker(coef, cache_root))


def with_extra_unit(sources: GeneratedSources) -> GeneratedSources:
    """The same kernels plus a unit no cache has seen (a new module, the same objects)."""
    name = f"x{uuid.uuid4().hex[:12]}"
    return GeneratedSources((*sources.files, (f"{name}.cpp",
                                              f'extern "C" int {name}() {{ return 1; }}\n')))


@pytest.fixture(scope="session")
def warm(cache_root):
    """A module built in this process: the session's ABI stamp object is then cached."""
    return flaregen.compile({"k": system(2.0)}, cache_dir=cache_root)


# --- damaged entries heal ----------------------------------------------------------------


def test_corrupted_extension_is_quarantined_and_rebuilt(warm, cache_root):
    first = run_worker(3.0, cache_root)
    so = Path(first["path"])
    size = so.stat().st_size
    with open(so, "r+b") as handle:  # flip 4 KiB in the middle, same size
        handle.seek(size // 2)
        block = handle.read(4096)
        handle.seek(size // 2)
        handle.write(bytes(b ^ 0xFF for b in block))
    assert so.stat().st_size == size and Cache(cache_root).published(first["key"]) is None

    # two processes find it damaged at once: one quarantines and rebuilds, under the lock
    results = [finish_worker(p) for p in [start_worker(3.0, cache_root) for _ in range(2)]]
    assert all(r["key"] == first["key"] and r["error"] < 1e-5 for r in results)
    assert sorted(r["from_cache"] for r in results) == [False, True]
    warned = [w for r in results for w in r["warnings"]]
    assert len(warned) == 1 and "differs from its sha256" in warned[0], warned
    assert "quarantine" in warned[0]
    assert list((cache_root / "quarantine").glob(f"modules-{first['key'][:16]}-*/*/{so.name}"))
    again = run_worker(3.0, cache_root)
    assert again["from_cache"] and again["warnings"] == [] and again["error"] < 1e-5


@pytest.mark.parametrize("damage", ["truncated", "empty", "flipped"])
def test_damaged_object_is_recompiled(warm, cache_root, damage):
    cache = Cache(cache_root)
    sources = generate({"k": system(4.0)})
    module = build(sources, cache_dir=cache_root)
    objects = json.loads((module.path.parent / MANIFEST).read_text())["objects"]
    kernel = next(key for name, key in objects.items() if name.startswith("u_"))
    obj = cache.object_path(kernel)
    data = obj.read_bytes()
    half = len(data) // 2
    obj.write_bytes({"truncated": data[:half], "empty": b"",
                     "flipped": data[:half] + bytes(b ^ 0xFF for b in data[half:])}[damage])

    with pytest.warns(CacheWarning, match=rf"{kernel[:16]}.*quarantine.*rebuilding"):
        other = build(with_extra_unit(sources), cache_dir=cache_root)
    assert not other.from_cache and other.key != module.key
    assert_evaluates(other, 4.0)
    assert cache.object_ok(kernel) and obj.read_bytes() == data


def test_recipe_copied_over_another_is_rejected(warm, cache_root):
    nonce = uuid.uuid4().hex
    recipes = {c: {"test": "swapped recipes", "coef": c, "nonce": nonce} for c in (6.0, 7.0)}
    modules = {c: build_recipe(r, lambda c=c: generate({"k": system(c)}), cache_dir=cache_root)
               for c, r in recipes.items()}
    files = {c: next(p for p in (cache_root / "recipes").glob("*.json")
                     if json.loads(p.read_text()).get("module") == m.key)
             for c, m in modules.items()}
    shutil.copyfile(files[7.0], files[6.0])  # recipe 6 now names module 7

    made = []

    def make():
        made.append(1)
        return generate({"k": system(6.0)})

    with pytest.warns(CacheWarning, match=r"recipes.*another recipe"):
        again = build_recipe(recipes[6.0], make, cache_dir=cache_root)
    assert made == [1] and again.key == modules[6.0].key
    assert_evaluates(again, 6.0)
    assert json.loads(files[6.0].read_text())["module"] == modules[6.0].key  # rewritten


# --- unusable caches and stuck locks -------------------------------------------------------


def test_cache_path_that_is_a_file(tmp_path):
    path = tmp_path / "not-a-folder"
    path.write_text("")
    with pytest.raises(CacheError, match=rf"{path} is not a folder.*FLAREGEN_CACHE"):
        flaregen.compile({"k": system(2.0)}, cache_dir=path)


def without_root_overrides():
    """A preexec_fn that drops root's permission overrides (CAP_DAC_OVERRIDE and
    CAP_DAC_READ_SEARCH) from the bounding set, so that the program run obeys file modes."""
    prctl = ctypes.CDLL(None, use_errno=True).prctl

    def drop() -> None:
        for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
            if prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
                os._exit(99)

    return drop


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses prctl when root")
@pytest.mark.parametrize("layout", ["empty", "populated"])
def test_read_only_cache_gives_a_clear_cli_error(warm, layout):
    """A cold build into a read-only folder (run as an unprivileged user when root)."""
    root = Path(tempfile.mkdtemp(prefix="fgt-ro-"))
    try:
        os.chmod(root, 0o755)
        cache = root / "cache"
        if layout == "populated":
            Cache(cache)
        sources = root / "sources"
        generate({"k": system(8.0)}, out=sources)
        for path in (cache, *cache.rglob("*")) if cache.exists() else ():
            os.chmod(path, 0o555)
        if not cache.exists():
            os.chmod(root, 0o555)
        code = ("import sys; from flaregen.cli import main; "
                f"sys.exit(main(['build', {str(sources)!r}, '--cache', {str(cache)!r}, "
                "'--quiet']))")
        run = subprocess.run([sys.executable, "-c", code], env=env_with_repo(), cwd=root,
                             capture_output=True, text=True, timeout=60,
                             preexec_fn=without_root_overrides() if os.geteuid() == 0 else None)
    finally:
        os.chmod(root, 0o755)
        shutil.rmtree(root)
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    assert run.stderr.startswith("flaregen: error: cannot ")
    assert f"in the build cache {cache}" in run.stderr and "FLAREGEN_CACHE" in run.stderr
    assert ("lock file" if layout == "populated" else "create the cache folders") in run.stderr


def test_lock_timeout_names_the_lock_file_and_its_holder(warm, cache_root, monkeypatch):
    sources = with_extra_unit(generate({"k": system(2.0)}))
    holder_code = ("import sys, time; from flaregen.build.cache import Cache; "
                   "\n"
                   "with Cache(sys.argv[1]).lock(sys.argv[2]):\n"
                   "    print('locked', flush=True); time.sleep(60)\n")
    from flaregen.build.compiler import portable_flags, requested_flags
    from flaregen.build.signature import plan_build
    from flaregen.resources import runtime_dir

    compiler = find_compiler()
    key = plan_build(sources.files, compiler,
                     portable_flags(compiler, requested_flags(None).flags), runtime_dir()).key
    holder = subprocess.Popen([sys.executable, "-c", holder_code, str(cache_root), key],
                              env=env_with_repo(), stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        monkeypatch.setenv("FLAREGEN_LOCK_TIMEOUT", "0.3")
        start = time.monotonic()
        with pytest.raises(CacheError) as caught:
            build(sources, cache_dir=cache_root)
        assert time.monotonic() - start < 5
        message = str(caught.value)
        assert str(Cache(cache_root).lock_path(key)) in message
        assert f"pid {holder.pid}" in message and "FLAREGEN_LOCK_TIMEOUT" in message
    finally:
        holder.kill()
        holder.wait()
    monkeypatch.setenv("FLAREGEN_LOCK_TIMEOUT", "soon")
    with pytest.raises(OptionError, match="FLAREGEN_LOCK_TIMEOUT='soon'"):
        build(sources, cache_dir=cache_root)


# --- compiler processes --------------------------------------------------------------------


@pytest.fixture
def fake_cxx(tmp_path, monkeypatch):
    """A sleeping fake compiler; returns (environment, marker, started folder)."""
    marker = f"fgt-fake-cxx-{uuid.uuid4().hex}"
    script = tmp_path / f"{marker}.py"
    script.write_text(FAKE_CXX.replace("MARKER", marker))
    started = tmp_path / "started"
    started.mkdir()
    env = {"FLAREGEN_CXX": f"{sys.executable} {script}", "FGT_STARTED": str(started)}
    yield env, marker, started
    for pid in processes_with(marker):  # only ours, should the test fail
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)


def processes_with(marker: str) -> list[int]:
    """Pids of live processes whose command line contains ``marker``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes()
                state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if marker.encode() in cmdline and state != "Z":
                found.append(int(entry.name))
    return found


def wait_for(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and prctl")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_compilers_die_with_a_killed_or_interrupted_build(fake_cxx, tmp_path, sig):
    env, marker, started = fake_cxx
    code = ("import sys; import flaregen\n"
            "s = flaregen.PolySystem.from_terms(['a'], {'o': [(2.0, (1,))]})\n"
            "flaregen.compile({'k': s}, cache_dir=sys.argv[1], jobs=2)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "cache")],
                            env=env_with_repo(**env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    try:
        assert wait_for(lambda: len(list(started.iterdir())) >= 2, 30), proc.stderr
        assert len(processes_with(marker)) >= 2
        os.kill(proc.pid, sig)  # the build's pid only, not its process group
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    assert wait_for(lambda: not processes_with(marker), 5), processes_with(marker)


def test_compiler_timeout(fake_cxx, tmp_path, monkeypatch):
    env, marker, _ = fake_cxx
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    monkeypatch.setenv("FLAREGEN_COMPILE_TIMEOUT", "0.5")
    start = time.monotonic()
    with pytest.raises(CompilationError, match=r"did not finish within 0\.5 s.*"
                                               r"FLAREGEN_COMPILE_TIMEOUT") as caught:
        flaregen.compile({"k": system(2.0)}, cache_dir=tmp_path / "cache")
    assert time.monotonic() - start < 10
    assert "killed (timeout)" in Path(caught.value.log_path).read_text()
    assert wait_for(lambda: not processes_with(marker), 5)


# --- flaregen cache info | clean ------------------------------------------------------------


def cli(capsys, *args: str) -> str:
    assert main(list(args)) == 0
    return capsys.readouterr().out


def test_cache_info_and_clean(warm, cache_root, tmp_path, capsys):
    root = tmp_path / "copy"
    shutil.copytree(cache_root, root, ignore=shutil.ignore_patterns("*.lock"))
    cache = Cache(root)
    keys = sorted(p.name for p in (root / "modules").iterdir())
    assert len(keys) >= 2 and all(cache.published(k) for k in keys)

    info = cli(capsys, "cache", "info", "--cache", str(root))
    assert f"folder: {root}\n" in info and "size: " in info and "oldest: " in info
    assert f"modules: {len(keys)}, objects: " in info

    old = time.time() - 3 * 86400
    os.utime(cache.module_dir(keys[0]), (old, old))
    out = cli(capsys, "cache", "clean", "--older-than", "1", "--cache", str(root))
    assert out.startswith("removed 1 modules, 0 objects")
    assert cache.published(keys[0]) is None and cache.published(keys[1]) is not None

    with cache.lock(keys[1]):  # a build holds this one: it is kept whole
        out = cli(capsys, "cache", "clean", "--cache", str(root))
    assert f"removed {len(keys) - 2} modules" in out and "kept 1 in use" in out
    assert cache.published(keys[1]) is not None

    out = cli(capsys, "cache", "clean", "--cache", str(root))
    assert out.startswith("removed 1 modules, 0 objects, 0 recipes")
    info = cli(capsys, "cache", "info", "--cache", str(root))
    assert "modules: 0, objects: 0, recipes: 0, logs: 0, sources: 0, quarantine: 0" in info
    assert not list((root / "locks").iterdir())
    assert "does not exist" in cli(capsys, "cache", "info", "--cache", str(tmp_path / "none"))
