"""The gamut fix: the native in-place version is numpy's, bit for bit, and refuses arrays it
would not fix in place."""

import numpy as np
import pytest

from flaregen.build.core import core
from flaregen.render.spectrum import GAMUT_FLOOR, gamut_fix


def _image(rng):
    image = rng.normal(0.0, 1.0, (37, 53, 3)).astype(np.float32)
    image[0, :5] = [[0.0, -0.0, 1.0], [-0.0, 0.0, -0.0], [-1.0, -2.0, -3.0], [0.0, 0.0, 0.0],
                    [np.float32(1e-38), -1e-38, 0.0]]
    image[1, 0] = [np.nan, 1.0, 2.0]
    image[1, 1] = [1.0, np.nan, -5.0]
    return image


def test_native_gamut_fix_is_numpys_bit_for_bit():
    image = _image(np.random.default_rng(3))
    expected = gamut_fix(image.copy(), GAMUT_FLOOR)
    native = image.copy()
    core().gamut_fix(native, GAMUT_FLOOR)
    assert np.array_equal(native.view(np.uint32), expected.view(np.uint32))
    # the rule itself, independently: each channel >= floor * max(0, largest channel)
    finite = np.isfinite(image).all(axis=-1)
    top = np.maximum(image.max(axis=-1), 0.0) * np.float32(GAMUT_FLOOR)
    assert np.all(native[finite] >= top[finite][:, None])
    kept_or_raised = (native == image) | (native == top[..., None])
    assert np.all(kept_or_raised | ~finite[..., None])


@pytest.mark.parametrize("bad", [np.zeros((4, 4, 3)), np.zeros((4, 4, 3), np.float32)[:, ::2],
                                 np.zeros((4, 4, 4), np.float32), np.zeros((4, 3), np.float32)])
def test_native_gamut_fix_refuses_what_it_would_copy(bad):
    with pytest.raises(ValueError, match="float32"):
        core().gamut_fix(bad, GAMUT_FLOOR)
