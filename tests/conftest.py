"""Shared fixtures: the session build cache, the C++ compiler (tests that compile kernels skip
without one) and bundled lenses (loaded once per session)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import flaregen as fg

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def cache_root(tmp_path_factory) -> Path:
    """One build cache for the whole session: each kernel unit compiles once (under
    pytest-xdist the workers share it: the cache's locks make that safe)."""
    if "PYTEST_XDIST_WORKER" in os.environ:  # the base temp of the whole run, not the worker's
        root = tmp_path_factory.getbasetemp().parent / "flaregen-cache"
        root.mkdir(exist_ok=True)
        return root
    return tmp_path_factory.mktemp("flaregen-cache")


@pytest.fixture(scope="session", autouse=True)
def _session_cache(cache_root):
    """Every build in the tests goes to the session cache, never the user's."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("FLAREGEN_CACHE", str(cache_root))
        yield


@pytest.fixture(scope="session")
def doublet():
    return fg.load_lens("doublet")


@pytest.fixture(scope="session")
def double_gauss():
    return fg.load_lens("double-gauss")


@pytest.fixture(scope="session")
def compiler():
    """The C++ compiler that kernel libraries are built with; skips the test without one."""
    from flaregen.build.compiler import find_compiler
    from flaregen.errors import CompilerNotFoundError

    try:
        return find_compiler()
    except CompilerNotFoundError as exc:
        pytest.skip(f"no C++ compiler: {exc}")
