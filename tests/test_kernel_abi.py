"""The prebuilt core and the kernel ABI: the core is built from the sources on disk, a stale
or missing core is one line saying what to run, a library of another ABI is refused (never
called) and rebuilt, and a render that needs no kernels compiles nothing."""

from __future__ import annotations

import hashlib
import importlib
import re
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

import flaregen as fg
from flaregen.build import build, build_counts, load_published
from flaregen.build.cache import Cache
from flaregen.build.compiler import portable_flags, requested_flags
from flaregen.build.core import core
from flaregen.build.loader import LIBRARY_NAME
from flaregen.build.signature import plan_build
from flaregen.codegen import generate
from flaregen.codegen.sources import GeneratedSources
from flaregen.errors import CacheError, CacheWarning, CoreError
from flaregen.render import PointLight, render_scene
from flaregen.resources import runtime_dir

core_module = importlib.import_module("flaregen.build.core")
OTHER_ABI = Path(__file__).parent / "data" / "abi" / "other_abi.cpp"


def scaled(scale: float) -> fg.PolySystem:
    return fg.PolySystem.from_terms(("a", "b"), {"o": [(scale, (1, 0)), (1.0, (0, 2))]})


def unique_sources() -> GeneratedSources:
    """A kernel (o = 3 a + b^2) and a unit no cache has seen: a new library key."""
    name = f"x{uuid.uuid4().hex[:12]}"
    files = generate({"k": scaled(3.0)}).files
    return GeneratedSources((*files, (f"{name}.cpp", f'extern "C" int {name}() {{ return 1; }}\n')))


def compile_library(compiler, tmp_path: Path, *defines: str) -> Path:
    out = tmp_path / f"other{len(defines)}.so"
    cmd = [*compiler.argv, "-std=c++17", "-O1", "-fPIC", "-shared", "-fvisibility=hidden",
           f"-I{runtime_dir()}", *defines, str(OTHER_ABI), "-o", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stderr[-3000:]
    return out


def plant(cache_root: Path, key: str, library: Path) -> None:
    """Publish ``library`` as the (sha256-valid) module ``key`` of the cache."""
    cache = Cache(cache_root)
    with cache.staging("planted") as stage:
        shutil.copy(library, stage / LIBRARY_NAME)
        cache.publish(stage, key, LIBRARY_NAME, {})


def test_core_is_built_from_the_sources_on_disk():
    native = core()
    header = (runtime_dir() / "flaregen_kernel.h").read_bytes()
    version = re.search(rb"#define FG_ABI_VERSION (\d+)", header)
    assert int(version.group(1)) == native.ABI_VERSION
    assert hashlib.sha256(header).hexdigest() == native.ABI_DIGEST
    files = sorted(p for p in runtime_dir().iterdir()
                   if p.suffix in (".h", ".hpp", ".cpp") or p.name == "CMakeLists.txt")
    listing = "".join(f"{p.name} {hashlib.sha256(p.read_bytes()).hexdigest()}\n" for p in files)
    assert hashlib.sha256(listing.encode()).hexdigest() == native.SOURCE_DIGEST


def test_stale_core_is_one_line_saying_what_to_run(tmp_path, monkeypatch):
    edited = tmp_path / "cpp_runtime"
    shutil.copytree(runtime_dir(), edited)
    with open(edited / "fg_render.hpp", "a") as f:
        f.write("// an edit after the install\n")
    monkeypatch.setattr(core_module, "default_runtime_dir", lambda: edited)
    with pytest.raises(CoreError, match="other C\\+\\+ sources") as caught:
        core_module._import_checked()
    assert "pip install" in str(caught.value) and "\n" not in str(caught.value)


def test_missing_core_is_one_line_at_the_cli(tmp_path):
    code = ("import sys; sys.modules['flaregen._core'] = None\n"
            "from flaregen.cli import main\n"
            f"sys.exit(main(['render', '--out', {str(tmp_path / 'x.exr')!r}]))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=False, cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("flaregen: error: the renderer core flaregen._core is not built")
    assert "pip install" in lines[0]
    assert not (tmp_path / "x.exr").exists()


def test_library_of_another_abi_is_refused_and_never_called(compiler, tmp_path, monkeypatch):
    mark = tmp_path / "called"
    monkeypatch.setenv("FGT_MARK", str(mark))
    native = core()
    other = compile_library(compiler, tmp_path)
    with pytest.raises(native.KernelAbiError, match="refused, not called") as caught:
        native.KernelLibrary(str(other))
    assert f"kernel ABI {native.ABI_VERSION + 1}" in str(caught.value)
    unstamped = compile_library(compiler, tmp_path, "-DFGT_NO_STAMP")
    with pytest.raises(native.KernelLibraryError, match="exports no fg_abi_version"):
        native.KernelLibrary(str(unstamped))
    with pytest.raises(native.KernelLibraryError, match="cannot load"):
        native.KernelLibrary(str(tmp_path / "absent.so"))
    assert not mark.exists()


def test_cached_library_of_another_abi_is_quarantined_and_rebuilt(compiler, tmp_path,
                                                                  monkeypatch):
    mark = tmp_path / "called"
    monkeypatch.setenv("FGT_MARK", str(mark))
    root = tmp_path / "cache"
    sources = unique_sources()
    key = plan_build(sources.files, compiler, portable_flags(compiler,
                                                             requested_flags(None).flags),
                     runtime_dir()).key
    other = compile_library(compiler, tmp_path)
    plant(root, key, other)
    with pytest.raises(CacheError, match="refused, not called"):
        load_published(key, cache_dir=root)
    with pytest.warns(CacheWarning, match="refused, not called"):
        module = build(sources, cache_dir=root)
    assert not module.from_cache and module.key == key
    x = np.array([[1.0, 2.0], [-0.5, 0.25]])
    np.testing.assert_allclose(module.evaluate("k", x)[:, 0], 3.0 * x[:, 0] + x[:, 1] ** 2,
                               rtol=1e-6)
    assert len(list((root / "quarantine").iterdir())) == 1
    assert not mark.exists()


def test_kernel_headers_other_than_the_cores_are_refused(tmp_path):
    runtime = tmp_path / "cpp_runtime"
    shutil.copytree(runtime_dir(), runtime)
    with open(runtime / "flaregen_kernel.h", "a") as f:
        f.write("// another kernel header\n")
    with pytest.raises(CoreError, match="not those the core was built with"):
        build(unique_sources(), cache_dir=tmp_path / "cache", runtime_dir=runtime)


def test_exact_render_derives_and_compiles_nothing(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("FLAREGEN_CACHE", str(root))
    before = build_counts()
    result = render_scene("doublet", PointLight(2.0, 1.5), exact=True, width=48, height=27,
                          wavelengths=1, samples=3000, ghosts_only=True, method="splat",
                          restrict_pupil=False)
    assert result.metadata["mode"] == "exact" and result.image.sum() > 0
    assert build_counts() == before
    assert not list(root.glob("objects/*.o")) and not list(root.glob("modules/*"))
