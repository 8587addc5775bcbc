"""A build process killed with SIGKILL takes its compilers with it, the driver's own children
(cc1plus) included, and the next build clears what it left in the cache's tmp/."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from flaregen.build import build
from flaregen.build.compiler import find_compiler
from flaregen.codegen.sources import GeneratedSources
from flaregen.errors import CompilerNotFoundError

try:
    find_compiler()
except CompilerNotFoundError:  # pragma: no cover
    pytest.skip("no C++ compiler", allow_module_level=True)

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

DATA = Path(__file__).parent / "data" / "build"
REPO = Path(__file__).resolve().parent.parent
BASE_FILES = tuple((name, (DATA / name).read_text())
                   for name in ("affine_f32.cpp", "product_f64.cpp", "registry.cpp"))
# compile-time evaluation that runs for minutes with the default flags (the loops stay
# under -fconstexpr-loop-limit; the operation limit ends it long after the test)
SPIN = """// {tag}
constexpr unsigned spin() {{
    unsigned s = 1;
    for (unsigned i = 0; i < 200000; ++i)
        for (unsigned j = 0; j < 200000; ++j) s = s * 1664525u + j;
    return s;
}}
extern "C" unsigned fgt_spin() {{ constexpr unsigned v = spin(); return v; }}
"""
WORKER = """
import json, sys
from flaregen.build import build
from flaregen.codegen.sources import GeneratedSources
request = json.load(open(sys.argv[1]))
build(GeneratedSources(tuple(map(tuple, request["files"]))), cache_dir=request["cache_dir"])
"""


def _stat(pid: int) -> tuple[str, str, int] | None:
    """(command, state, parent pid) of a live process, None if it is gone or a zombie."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    command, rest = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:]
    state, ppid = rest.split()[:2]
    return None if state in "ZX" else (command, state, int(ppid))


def _descendants(root: int) -> dict[int, str]:
    """Every live process below ``root``, pid -> command."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (info := _stat(int(entry.name))) is not None:
            parents[int(entry.name)] = info
    found, frontier = {}, {root}
    while frontier:
        frontier = {pid for pid, (_, _, ppid) in parents.items() if ppid in frontier}
        found.update({pid: parents[pid][0] for pid in frontier})
    return found


def _compiling_spin(pids) -> bool:
    """Whether one of ``pids`` is the compiler proper (cc1plus) working on spin.cpp (not,
    e.g., the flag probe's short run)."""
    for pid in pids:
        try:
            if b"spin.cpp" in Path(f"/proc/{pid}/cmdline").read_bytes() and (
                    _stat(pid) or ("",))[0] == "cc1plus":
                return True
        except OSError:
            pass
    return False


def test_sigkilled_build_leaves_no_compiler_and_the_next_build_clears_tmp(cache_root,
                                                                          tmp_path):
    build(GeneratedSources(BASE_FILES), cache_dir=cache_root)  # the bindings, once
    request = tmp_path / "request.json"
    files = [*BASE_FILES, ("spin.cpp", SPIN.format(tag=uuid.uuid4()))]
    request.write_text(json.dumps({"cache_dir": str(cache_root), "files": files}))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO),
                                                       os.environ.get("PYTHONPATH", "")]))
    env.pop("FLAREGEN_CXXFLAGS", None)
    before = set((cache_root / "tmp").iterdir())
    worker = subprocess.Popen([sys.executable, "-c", WORKER, str(request)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    compilers: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 120
        while not _compiling_spin(compilers) and time.monotonic() < deadline:
            assert worker.poll() is None, worker.communicate()[1]
            time.sleep(0.1)
            compilers = _descendants(worker.pid)
        assert _compiling_spin(compilers), compilers
        assert [p for p in (cache_root / "tmp").iterdir() if p not in before]  # its scratch
        time.sleep(0.5)  # the compiler runs on
        worker.kill()  # SIGKILL: no Python code of the worker runs
        worker.wait()
        deadline = time.monotonic() + 10
        while any(_stat(pid) for pid in compilers) and time.monotonic() < deadline:
            time.sleep(0.1)
        survivors = {pid: name for pid, name in compilers.items() if _stat(pid)}
        assert not survivors, f"compilers outlived the killed build: {survivors}"
    finally:
        for pid in compilers:
            if _stat(pid):  # pragma: no cover - only when the test fails
                os.kill(pid, signal.SIGKILL)
    left = [p for p in (cache_root / "tmp").iterdir() if p not in before]
    assert left, "the killed build left its scratch folder (what this test is about)"

    quick = f"// {uuid.uuid4()}\nextern \"C\" int fgt_quick() {{ return 1; }}\n"
    build(GeneratedSources((*BASE_FILES, ("quick.cpp", quick))), cache_dir=cache_root)
    assert not [p for p in left if p.exists()]
