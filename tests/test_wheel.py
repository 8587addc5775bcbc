"""A clean clone builds a wheel whose prebuilt core, kernel headers and templates work without
the source tree: the core loads, matches the headers it ships, and serves a kernel library
compiled at run time (slow: it compiles the core, as `pip install` does)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow

# Run from the unpacked wheel only: drop an editable install's import redirection.
PROBE = """
import json, sys
sys.meta_path = [f for f in sys.meta_path if "ScikitBuild" not in type(f).__name__]
sys.path.insert(0, sys.argv[1])
import numpy as np
import flaregen as fg
from flaregen.build.core import core
from flaregen.resources import runtime_dir, templates_dir
system = fg.PolySystem.from_terms(("a", "b"), {"o": [(2.0, (1, 0)), (3.0, (0, 2))]})
module = fg.compile({"k": system})
print(json.dumps({"flaregen": fg.__file__, "core": core().__file__,
                  "runtime": str(runtime_dir()), "templates": str(templates_dir()),
                  "values": module.evaluate("k", np.array([[1.0, 2.0], [0.5, -1.0]])).tolist()}))
"""


def test_clean_clone_builds_a_working_wheel(tmp_path, compiler):
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(REPO), str(clone)],
                   check=True, timeout=300)
    wheels = tmp_path / "wheels"
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                            "-w", str(wheels), str(clone)], capture_output=True, text=True,
                           timeout=1800, check=False)
    assert built.returncode == 0, built.stderr[-4000:]
    (wheel,) = wheels.glob("flaregen-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert any(n.startswith("flaregen/_core.") and n.endswith(".so") for n in names)
    for shipped in ("flaregen/cpp_runtime/flaregen_kernel.h",
                    "flaregen/cpp_runtime/flaregen_kernel_impl.h",
                    "flaregen/cpp_runtime/CMakeLists.txt", "flaregen/templates/abi.cpp.j2",
                    "flaregen/templates/registry.cpp.j2", "flaregen/build/core.py"):
        assert shipped in names
    target = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(target)
    run = subprocess.run([sys.executable, "-c", PROBE, str(target)], capture_output=True,
                         text=True, timeout=600, check=False,
                         env={"PATH": "/usr/bin:/bin", "FLAREGEN_CACHE": str(tmp_path / "c"),
                              "HOME": str(tmp_path)})
    assert run.returncode == 0, run.stderr[-4000:]
    facts = json.loads(run.stdout.strip().splitlines()[-1])
    for key in ("flaregen", "core", "runtime", "templates"):
        assert facts[key].startswith(str(target)), facts
    assert facts["values"] == [[14.0], [4.0]]  # 2a + 3b^2
