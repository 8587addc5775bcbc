"""The reflectance tables' disk cache: a warm build reads what a cold one computed, equal to
the last bit; a damaged file is quarantined, reported and rebuilt; another coating is another
table."""

from __future__ import annotations

import numpy as np
import pytest

from flaregen.errors import CacheWarning
from flaregen.kernels import lens_paths, render_wavelengths
from flaregen.lens.coating import coating_from_text
from flaregen.render import array_cache
from flaregen.render.reflectance import reflectance_tables
from flaregen.render.stages.optics import with_coating


def _tables(lens):
    paths = lens_paths(lens, True, (2,), None, "top:3")
    return reflectance_tables(lens, paths, render_wavelengths(3)).table


def test_warm_tables_equal_cold_ones_and_damage_is_rebuilt(double_gauss, tmp_path,
                                                           monkeypatch):
    monkeypatch.setenv("FLAREGEN_CACHE", str(tmp_path))
    monkeypatch.setattr(array_cache, "_memory", {})
    cold = _tables(double_gauss)
    files = sorted((tmp_path / "arrays" / "reflectance").glob("*.npy"))
    assert files and not list((tmp_path / "arrays" / "reflectance").glob("*.tmp"))
    array_cache._memory.clear()
    assert np.array_equal(_tables(double_gauss), cold)  # read back from disk
    files[0].write_bytes(b"not a table")
    array_cache._memory.clear()
    with pytest.warns(CacheWarning, match="damaged cache entry"):
        assert np.array_equal(_tables(double_gauss), cold)  # recomputed, and stored again
    assert any((tmp_path / "quarantine").iterdir())
    assert np.load(files[0]).shape[1:] == (2, cold.shape[2])
    coated = with_coating(double_gauss, "MgF2")
    assert coating_from_text("MgF2") is not None
    assert not np.array_equal(_tables(coated), cold)
