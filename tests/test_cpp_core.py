"""The renderer core builds and passes its C++ unit tests without Python (tests/cpp/), with
-Wall -Wextra -Werror and under AddressSanitizer and UndefinedBehaviorSanitizer."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from flaregen.build.compiler import find_compiler
from flaregen.errors import CompilerNotFoundError
from flaregen.resources import runtime_dir

SOURCE = Path(__file__).parent / "cpp" / "test_core.cpp"

try:
    COMPILER = find_compiler()
except CompilerNotFoundError as exc:
    pytest.skip(f"no C++ compiler: {exc}", allow_module_level=True)


def _build_and_run(tmp_path: Path, flags: list[str], name: str) -> str:
    exe = tmp_path / name
    cmd = [*COMPILER.argv, "-std=c++17", "-pthread", f"-I{runtime_dir()}", *flags,
           str(SOURCE), "-o", str(exe)]
    build = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert build.returncode == 0, build.stderr[-4000:]
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    return run.stdout


def test_core_compiles_warning_free_and_passes(tmp_path):
    out = _build_and_run(tmp_path, ["-O2", "-Wall", "-Wextra", "-Werror"], "core")
    assert "ok: 0 failure(s)" in out


@pytest.mark.slow
def test_core_renders_under_sanitizers(tmp_path):
    probe = subprocess.run([*COMPILER.argv, "-fsanitize=address,undefined", "-x", "c++", "-",
                            "-o", str(tmp_path / "probe")], input="int main() { return 0; }\n",
                           capture_output=True, text=True, timeout=120, check=False)
    if probe.returncode != 0:
        pytest.skip("the compiler has no address/undefined sanitizers here")
    out = _build_and_run(tmp_path, ["-O1", "-g", "-fsanitize=address,undefined",
                                    "-fno-sanitize-recover=undefined",
                                    "-fno-omit-frame-pointer"], "core_sanitized")
    assert "ok: 0 failure(s)" in out
