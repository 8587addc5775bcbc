"""Every ``python`` block of README.md and docs/src/**/*.md runs as written, each in a fresh
process in an empty folder (renders in the docs are sized small by their authors)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks() -> list:
    files = [ROOT / "README.md", *sorted((ROOT / "docs" / "src").rglob("*.md"))]
    out = []
    for path in files:
        if path.is_file():
            for k, code in enumerate(BLOCK.findall(path.read_text("utf-8"))):
                out.append(pytest.param(code, id=f"{path.relative_to(ROOT)}#{k + 1}"))
    return out


@pytest.mark.parametrize("code", _blocks())
def test_python_block_runs_as_written(code, tmp_path, cache_root):
    env = {**os.environ, "FLAREGEN_CACHE": str(cache_root), "PYTHONUNBUFFERED": "1"}
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr[-3000:]


def test_the_docs_have_python_blocks():
    ids = [p.id for p in _blocks()]
    assert any(i.startswith("README.md") for i in ids)
    assert any(i.startswith("docs/src/") for i in ids)
