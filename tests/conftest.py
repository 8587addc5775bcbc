"""Shared fixtures: bundled lenses (loaded once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

import flaregen as fg

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def doublet():
    return fg.load_lens("doublet")


@pytest.fixture(scope="session")
def double_gauss():
    return fg.load_lens("double-gauss")
