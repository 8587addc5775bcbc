"""Build stage: compile, cache, lock and load hand-written kernels (tests/data/build/).

Kernel libraries compile at run time (the renderer core is the prebuilt flaregen._core); one
session-wide cache directory is shared, and every build compiles one small unit at most. Tests
that need a new module add a unique comment to a unit. Skipped when no C++ compiler is found.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
import warnings
from pathlib import Path

import numpy as np
import pytest

from flaregen.build import build, build_counts, build_recipe
from flaregen.build.cache import MANIFEST, Cache
from flaregen.build.compiler import (
    NATIVE_FLAGS,
    Compiler,
    find_compiler,
    portable_flags,
    requested_flags,
)
from flaregen.build.signature import plan_build
from flaregen.codegen.sources import GeneratedSources
from flaregen.errors import (
    CacheWarning,
    CompilationError,
    CompilerNotFoundError,
    FlaregenError,
    InputError,
    OptionError,
)
from flaregen.resources import runtime_dir

try:
    COMPILER = find_compiler()
except CompilerNotFoundError as exc:
    pytest.skip(f"no C++ compiler: {exc}", allow_module_level=True)

DATA = Path(__file__).parent / "data" / "build"
REPO = Path(__file__).resolve().parent.parent
BASE_FILES = tuple((name, (DATA / name).read_text())
                   for name in ("affine_f32.cpp", "product_f64.cpp", "registry.cpp"))
RAYS = np.array([[1.0, 2.0], [3.0, 4.0], [-0.5, 0.25]])


def affine(X, scale=2.0):
    X = np.asarray(X, dtype=np.float64)
    return np.stack([scale * X[:, 0] + X[:, 1] ** 2, X[:, 0] - X[:, 1]], axis=1)


def with_unit(name: str, text: str, files=BASE_FILES) -> GeneratedSources:
    """The base sources plus (or with a replaced) unit ``name``."""
    return GeneratedSources((*(f for f in files if f[0] != name), (name, text)))


def fresh_unit() -> tuple[str, str]:
    """A unit no cache has seen: a new module key for every call."""
    return "slow_unit.cpp", f"// {uuid.uuid4()}\nextern \"C\" int fgt_marker() {{ return 1; }}\n"


def planned_key(sources: GeneratedSources, runtime: Path | None = None) -> str:
    flags = portable_flags(COMPILER, requested_flags(None).flags)
    return plan_build(sources.files, COMPILER, flags, runtime or runtime_dir()).key


@pytest.fixture(scope="session", autouse=True)
def _no_user_flags():
    """Keys in these tests assume the default flags."""
    with pytest.MonkeyPatch.context() as patch:
        patch.delenv("FLAREGEN_CXXFLAGS", raising=False)
        yield


@pytest.fixture(scope="session")
def first_build(cache_root):
    """The session's first build (its ABI stamp may be cached); returns (module, progress
    calls)."""
    calls = []
    module = build(GeneratedSources(BASE_FILES), cache_dir=cache_root,
                   progress=lambda *args: calls.append(args))
    return module, calls


@pytest.fixture
def base(first_build):
    return first_build[0]


@pytest.fixture
def wrapper_env(tmp_path):
    """Environment for a process that compiles through tests/data/build/fake_cxx.sh."""
    env = dict(os.environ, FLAREGEN_CXX=f"sh {DATA / 'fake_cxx.sh'}",
               FGT_REAL_CXX=" ".join(COMPILER.argv), FGT_LOG=str(tmp_path / "cxx.log"),
               FGT_STARTED=str(tmp_path / "started"), FGT_DELAY="0",
               PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    return env


def start_worker(sources: GeneratedSources, cache_root: Path, env: dict, tmp_path: Path,
                 tag: str) -> subprocess.Popen:
    request = tmp_path / f"request-{tag}.json"
    request.write_text(json.dumps({"cache_dir": str(cache_root), "files": sources.files}))
    return subprocess.Popen([sys.executable, str(DATA / "worker.py"), str(request)], env=env,
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def finish_worker(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def cxx_log(env: dict) -> list[str]:
    path = Path(env["FGT_LOG"])
    return path.read_text().splitlines() if path.exists() else []


# --- build and evaluate ---------------------------------------------------------------------


def test_first_build_compiles_and_reports_progress(first_build, cache_root):
    module, calls = first_build
    assert not module.from_cache
    assert module.path.is_file() and module.path.parent == Cache(cache_root).module_dir(module.key)
    # fg_abi.cpp (the ABI stamp) may come from the session cache when another file built first
    labels = {label.split(" (")[0] for _, _, label in calls}
    assert {"fg_abi.cpp", "affine_f32.cpp", "product_f64.cpp", "registry.cpp", "link"} == labels
    assert [done for done, _, _ in calls] == list(range(1, len(calls) + 1))
    assert calls[-1][0] == calls[-1][1] == 5
    manifest = json.loads((module.path.parent / MANIFEST).read_text())
    assert manifest["key"] == module.key
    assert manifest["files"] == ["affine_f32.cpp", "product_f64.cpp", "registry.cpp"]
    assert manifest["compiler_version"] == COMPILER.version


def test_batch_soa_and_scalar_evaluation(base):
    expected = affine(RAYS)
    batch = base.evaluate("affine_f32", RAYS)
    assert batch.dtype == np.float32 and batch.shape == (3, 2) and batch.flags.c_contiguous
    np.testing.assert_allclose(batch, expected, rtol=1e-6)
    np.testing.assert_allclose(base.evaluate_scalar("affine_f32", RAYS), expected, rtol=1e-6)
    soa = np.ascontiguousarray(RAYS.T, dtype=np.float32)
    out = np.empty((2, 3), dtype=np.float32)
    assert base.evaluate_soa("affine_f32", soa, out=out) is out
    np.testing.assert_allclose(out, expected.T, rtol=1e-6)

    rng = np.random.default_rng(1)
    X = rng.normal(size=(10_000, 3))
    want = X[:, :1] * X[:, 1:2] + X[:, 2:]
    for got in (base.evaluate("product_f64", X, threads=2), base.evaluate_scalar("product_f64", X),
                base.evaluate_soa("product_f64", np.ascontiguousarray(X.T)).T):
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)  # FMA contraction
    assert base.evaluate("product_f64", np.empty((0, 3))).shape == (0, 1)


def test_registry_metadata(base):
    assert [k.name for k in base.kernels] == ["affine_f32", "product_f64"]
    affine_info, product = base.kernels
    assert (affine_info.index, affine_info.form, affine_info.dtype) == (0, "naive", "float32")
    assert affine_info.inputs == ("x", "y") and affine_info.outputs == ("u", "v")
    assert affine_info.terms_per_output == (2, 2) and affine_info.terms == 4
    assert affine_info.reflections == () and affine_info.wavelength_nm is None
    assert (affine_info.muls, affine_info.adds, affine_info.fmas) == (1, 2, 1)
    assert base.kernel("product_f64") == product
    assert product.reflections == (3, 1) and product.wavelength_nm == 550.0
    assert product.inputs == ("a", "b", "c") and product.terms == 2
    with pytest.raises(AttributeError):
        product.name = "other"


def test_bad_arguments_raise_clear_errors(base):
    with pytest.raises(OptionError, match=r"no kernel 'nope'.*affine_f32, product_f64"):
        base.kernel("nope")
    with pytest.raises(InputError, match=r"shape \(N, 2\)"):
        base.evaluate("affine_f32", np.zeros((4, 3)))
    with pytest.raises(InputError, match=r"shape \(N, 3\)"):
        base.evaluate_scalar("product_f64", np.zeros(3))
    with pytest.raises(InputError, match=r"float32 array of shape \(2, N\)"):
        base.evaluate_soa("affine_f32", np.zeros((2, 5)))  # float64, not the kernel's dtype
    with pytest.raises(InputError, match=r"not C-contiguous"):
        base.evaluate_soa("product_f64", np.zeros((5, 3)).T)
    with pytest.raises(InputError, match=r"shape \(1, 5\)"):
        base.evaluate_soa("product_f64", np.zeros((3, 5)), out=np.zeros((1, 4)))
    with pytest.raises(OptionError, match="threads"):
        base.evaluate("product_f64", np.zeros((2, 3)), threads=0)
    with pytest.raises(InputError, match=r"no \.cpp file"):
        build(GeneratedSources((("notes.txt", "x"),)))
    with pytest.raises(InputError, match="plain file name"):
        build(GeneratedSources((("../evil.cpp", ""),)))
    with pytest.raises(OptionError, match="jobs"):
        build(GeneratedSources(BASE_FILES), jobs=0)
    with pytest.raises(OptionError, match="flags"):
        build(GeneratedSources(BASE_FILES), flags=3)


# --- the cache ------------------------------------------------------------------------------


def test_second_build_is_a_cache_hit(base, cache_root):
    before = build_counts()["compiled"]
    again = build(GeneratedSources(BASE_FILES), cache_dir=cache_root)
    assert again.from_cache and build_counts()["compiled"] == before  # nothing compiled
    assert again.key == base.key and again.native is base.native and again.path == base.path


def test_cache_hit_in_a_fresh_process_runs_no_compile(base, cache_root, wrapper_env, tmp_path):
    result = finish_worker(start_worker(GeneratedSources(BASE_FILES), cache_root, wrapper_env,
                                        tmp_path, "hit"))
    assert result["key"] == base.key and result["from_cache"]
    np.testing.assert_allclose(result["affine"], affine([[1, 2], [3, 4]]))
    assert cxx_log(wrapper_env) == ["--version"]  # identified, nothing compiled or probed


def test_flag_change_changes_every_key():
    sources = GeneratedSources(BASE_FILES)
    flags = requested_flags(None).flags
    plain = plan_build(sources.files, COMPILER, flags, runtime_dir())
    same = plan_build(sources.files, COMPILER, flags, runtime_dir())
    other = plan_build(sources.files, COMPILER, (*flags, "-DFGT_FLAG=1"), runtime_dir())
    assert plain == same
    assert plain.key != other.key
    assert not {u.key for u in plain.units} & {u.key for u in other.units}
    assert requested_flags("-DX=1").flags == (*flags, "-DX=1")
    assert requested_flags(["-O1"]).flags == ("-O1", "-fPIC")


def test_flaregen_cxxflags_extend_the_flags(monkeypatch):
    monkeypatch.setenv("FLAREGEN_CXXFLAGS", "-DA=1 '-DB=two words'")
    assert requested_flags(None).flags[-2:] == ("-DA=1", "-DB=two words")


def test_runtime_header_change_changes_the_keys(base, cache_root, tmp_path):
    runtime = tmp_path / "runtime"
    shutil.copytree(runtime_dir(), runtime)
    sources = GeneratedSources(BASE_FILES)
    # Same header texts elsewhere: same key, and build() with runtime_dir= finds the module.
    assert planned_key(sources, runtime) == base.key
    assert build(sources, cache_dir=cache_root, runtime_dir=runtime).from_cache

    before = plan_build(sources.files, COMPILER, requested_flags(None).flags, runtime)
    with open(runtime / "flaregen_kernel.h", "a") as header:
        header.write("// a comment changes every object key\n")
    after = plan_build(sources.files, COMPILER, requested_flags(None).flags, runtime)
    assert after.key != before.key
    assert not {u.key for u in before.units} & {u.key for u in after.units}
    assert all(u.includes[0] == runtime for u in after.units)


def test_renderer_header_change_keeps_the_kernel_objects(tmp_path):
    """Kernel libraries include only the kernel ABI headers: editing the renderer (part of
    the prebuilt core) changes no key, so nothing compiles at run time."""
    runtime = tmp_path / "runtime"
    shutil.copytree(runtime_dir(), runtime)
    sources = GeneratedSources(BASE_FILES)
    before = plan_build(sources.files, COMPILER, requested_flags(None).flags, runtime)
    with open(runtime / "fg_renderer.hpp", "a") as header:
        header.write("// a renderer change\n")
    after = plan_build(sources.files, COMPILER, requested_flags(None).flags, runtime)
    assert after == before


def test_generated_header_is_part_of_the_key():
    sources = with_unit("scale.h", "#define S 1\n")
    changed = with_unit("scale.h", "#define S 2\n")
    keys = plan_build(sources.files, COMPILER, requested_flags(None).flags, runtime_dir())
    other = plan_build(changed.files, COMPILER, requested_flags(None).flags, runtime_dir())
    assert keys.key != other.key
    assert keys.units[0].key == other.units[0].key  # the ABI stamp does not see it


def test_two_modules_side_by_side(base, cache_root):
    scaled = (DATA / "affine_f32.cpp").read_text().replace("2.0f", "FGT_SCALE")
    sources = GeneratedSources((*BASE_FILES[1:],
                                ("affine_f32.cpp", '#include "fgt_scale.h"\n' + scaled),
                                ("fgt_scale.h", "#define FGT_SCALE 3.0f\n")))
    other = build(sources, cache_dir=cache_root, jobs=1)
    assert not other.from_cache and other.key != base.key and other.native is not base.native
    np.testing.assert_allclose(other.evaluate("affine_f32", RAYS), affine(RAYS, 3.0), rtol=1e-6)
    np.testing.assert_allclose(base.evaluate("affine_f32", RAYS), affine(RAYS, 2.0), rtol=1e-6)
    np.testing.assert_allclose(other.evaluate_scalar("affine_f32", RAYS), affine(RAYS, 3.0),
                               rtol=1e-6)
    assert other.native.path == str(other.path) != base.native.path
    # each library is opened RTLD_LOCAL: its registry never enters the global namespace
    with pytest.raises(AttributeError):
        ctypes.CDLL(None).fg_registry  # noqa: B018


def test_concurrent_builds_of_one_module(base, cache_root, wrapper_env, tmp_path):
    sources = with_unit(*fresh_unit())
    key = planned_key(sources)
    wrapper_env["FGT_DELAY"] = "2"  # the first builder holds the lock while the second waits
    procs = [start_worker(sources, cache_root, wrapper_env, tmp_path, str(i)) for i in range(2)]
    results = [finish_worker(p) for p in procs]
    assert [r["key"] for r in results] == [key, key]
    assert sorted(r["from_cache"] for r in results) == [False, True]
    for r in results:
        np.testing.assert_allclose(r["affine"], affine([[1, 2], [3, 4]]))
    compiles = [line for line in cxx_log(wrapper_env) if "slow_unit.cpp" in line]
    assert len(compiles) == 1
    cache = Cache(cache_root)
    assert [p.name for p in (cache_root / "modules").iterdir()].count(key) == 1
    assert cache.published(key) is not None
    assert not [p for p in (cache_root / "tmp").iterdir() if key[:16] in p.name]


def test_killed_build_leaves_nothing_mistaken_for_a_module(base, cache_root, wrapper_env,
                                                           tmp_path):
    sources = with_unit(*fresh_unit())
    key = planned_key(sources)
    wrapper_env["FGT_DELAY"] = "60"
    proc = start_worker(sources, cache_root, wrapper_env, tmp_path, "killed")
    started = Path(wrapper_env["FGT_STARTED"])
    deadline = time.monotonic() + 60
    while not started.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert started.exists(), proc.communicate()[1]
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    cache = Cache(cache_root)
    assert cache.published(key) is None and not cache.module_dir(key).exists()

    module = build(sources, cache_dir=cache_root)  # the dead builder's locks are released
    assert not module.from_cache and module.key == key
    np.testing.assert_allclose(module.evaluate("affine_f32", RAYS), affine(RAYS), rtol=1e-6)
    assert cache.published(key) == module.path


@pytest.mark.parametrize("damage", ["no manifest", "bad json", "wrong key", "truncated"])
def test_damaged_module_dir_is_rebuilt(base, cache_root, damage):
    cache = Cache(cache_root)
    sources = with_unit(*fresh_unit())
    key = planned_key(sources)
    folder = cache.module_dir(key)
    folder.mkdir()
    so = folder / base.path.name
    so.write_bytes(b"\x7fELF half a library")
    good = {"format": 1, "key": key, "module": so.name, "size": so.stat().st_size}
    manifest = {"no manifest": None, "bad json": "{", "wrong key": {**good, "key": "0" * 64},
                "truncated": {**good, "size": 10**6}}[damage]
    if manifest is not None:
        text = manifest if isinstance(manifest, str) else json.dumps(manifest)
        (folder / MANIFEST).write_text(text)
    stale = cache_root / "tmp" / "module-stale-leftover"
    stale.mkdir()
    (stale / so.name).write_bytes(b"partial")
    two_days_ago = time.time() - 2 * 86400
    os.utime(stale, (two_days_ago, two_days_ago))
    assert cache.published(key) is None

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = build(sources, cache_dir=cache_root)
    # an entry without a readable manifest is reported as damaged; a manifest that names
    # another key or size is simply not this module's
    damaged = [w for w in caught if issubclass(w.category, CacheWarning)]
    assert len(damaged) == (damage in ("no manifest", "bad json")), [str(w.message)
                                                                      for w in caught]
    assert not module.from_cache
    np.testing.assert_allclose(module.evaluate("affine_f32", RAYS), affine(RAYS), rtol=1e-6)
    assert cache.published(key) == module.path and module.path.stat().st_size > 1000
    assert not stale.exists()


# --- failures -------------------------------------------------------------------------------


def test_compile_error_shows_command_and_log(base, cache_root):
    sources = with_unit("broken.cpp", "int broken( {\n")
    modules_before = set((cache_root / "modules").iterdir())
    with pytest.raises(CompilationError) as caught:
        build(sources, cache_dir=cache_root)
    err = caught.value
    message = str(err)
    assert "compiling broken.cpp failed" in message and "error" in message
    assert "command:" in message and err.log_path in message
    assert "-c" in err.cmd and any(arg.endswith("broken.cpp") for arg in err.cmd)
    log = Path(err.log_path)
    assert log.is_file() and log.parent == cache_root / "logs"
    assert "error" in log.read_text() and "broken.cpp" in log.read_text()
    assert set((cache_root / "modules").iterdir()) == modules_before
    assert not [p for p in (cache_root / "tmp").iterdir() if p.name.startswith("module-")]


def test_module_that_does_not_import_is_not_kept(base, cache_root):
    registry = (DATA / "registry.cpp").read_text().replace(
        "fgt_product_f64_scalar}", "fgt_undefined_kernel}").replace(
        "void fgt_product_f64_scalar(", "void fgt_undefined_kernel(")
    sources = with_unit("registry.cpp", registry)
    key = planned_key(sources)
    with pytest.raises(CompilationError, match=r"undefined symbol.*fgt_undefined") as caught:
        build(sources, cache_dir=cache_root)
    assert "-shared" in caught.value.cmd and Path(caught.value.log_path).is_file()
    assert not Cache(cache_root).module_dir(key).exists()


def test_portable_fallback_drops_native_flags(tmp_path):
    script = tmp_path / "picky_cxx.sh"
    script.write_text('case "$*" in *-march=native*) exit 1 ;; esac\n')
    picky = Compiler(("sh", str(script)), "picky 1.0")
    flags = requested_flags(None).flags
    with pytest.warns(RuntimeWarning, match="-march=native"):
        portable = portable_flags(picky, flags)
    assert portable == tuple(f for f in flags if f not in NATIVE_FLAGS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert portable_flags(picky, flags) == portable  # probed once, warned once
    assert portable_flags(COMPILER, flags) == flags


def test_missing_compiler(monkeypatch, tmp_path):
    monkeypatch.setenv("FLAREGEN_CXX", "/nonexistent")
    with pytest.raises(CompilerNotFoundError, match="FLAREGEN_CXX") as caught:
        build(GeneratedSources(BASE_FILES), cache_dir=tmp_path)
    assert isinstance(caught.value, FlaregenError)


def test_recipe_maps_straight_to_the_published_module(base, cache_root):
    calls = []

    def make():
        calls.append(1)
        return GeneratedSources(BASE_FILES)

    recipe = {"what": "the test kernels", "nonce": uuid.uuid4().hex}
    first = build_recipe(recipe, make, cache_dir=cache_root)
    again = build_recipe(recipe, make, cache_dir=cache_root)
    assert len(calls) == 1 and first.key == again.key == base.key and again.from_cache
    other = build_recipe({**recipe, "what": "other"}, make, cache_dir=cache_root)
    assert len(calls) == 2 and other.key == base.key
