"""A frame's array work done natively is numpy's, bit for bit: the starburst's placement
(:func:`~flaregen.render.starburst.place` of a scaled pattern) and the layers' assembly (plus
0, gamut fix, image, ghosts' image)."""

import numpy as np
import pytest

from flaregen.build.core import core
from flaregen.render.spectrum import GAMUT_FLOOR
from flaregen.render.stages.outputs import _image_and_ghosts, _numpy_image_and_ghosts
from flaregen.render.starburst import place


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint32)


@pytest.mark.parametrize("x, y", [(37.3, 20.7), (0.0, 0.0), (95.5, 59.25), (-9.5, 3.125),
                                  (40.0, 30.5), (120.0, 10.0), (48.61803398875, 31.4142)])
def test_place_burst_is_place_of_the_scaled_burst(x, y):
    rng = np.random.default_rng(4)
    image = rng.normal(0.0, 1e-3, (60, 96, 3)).astype(np.float32)
    burst = (rng.normal(size=(21, 21, 3)) * 10.0 ** rng.uniform(-40, -3, (21, 21, 3)))
    burst = burst.astype(np.float32)
    gain = np.float32(11.395439)
    x, y = np.float64(x), np.float64(y)  # as the chief ray's pixel comes (float64 weights)
    expected = place(image.copy(), burst * gain, x, y)
    for threads in (1, 2, 7):  # bands of rows: each pixel's four offsets still in order
        native = image.copy()
        core().place_burst(native, burst, gain, x, y, threads)
        assert np.array_equal(_bits(native), _bits(expected))


def test_place_burst_refuses_what_it_cannot_write():
    burst = np.zeros((5, 5, 3), np.float32)
    with pytest.raises(ValueError, match="float32"):
        core().place_burst(np.zeros((8, 8, 3)), burst, np.float32(1.0), 1.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        core().place_burst(np.zeros((8, 8, 3), np.float32), burst, np.float32(1.0),
                           float("nan"), 1.0)


def _layers(rng, count: int) -> list[np.ndarray]:
    layers = [rng.normal(0.0, 1.0, (37, 61, 3)).astype(np.float32) for _ in range(count)]
    layers[0][0, :4] = [[-0.0, -0.0, -0.0], [np.nan, 1.0, -2.0], [0.0, -0.0, 3.0],
                        [-1.0, -2.0, -3.0]]
    if count > 1:
        layers[1][0, :2] = [[-0.0, -0.0, 1.0], [2.0, np.nan, -0.0]]
    return layers


@pytest.mark.parametrize("count, threads", [(1, 1), (2, 1), (2, 2), (3, 5), (5, 1)])
@pytest.mark.parametrize("fix", [True, False])
@pytest.mark.parametrize("keep", [True, False])
def test_combine_layers_is_numpys(count, threads, fix, keep):
    layers = _layers(np.random.default_rng(count), count)
    reference = [layer.copy() for layer in layers]
    image, ghosts = _numpy_image_and_ghosts(reference, fix)
    native_image, native_ghosts = _image_and_ghosts(layers, fix, keep, threads)
    assert np.array_equal(_bits(native_image), _bits(image))
    assert np.array_equal(_bits(native_ghosts), _bits(ghosts))
    if keep:  # the layers are returned: fixed as numpy fixes them, the images apart
        for native, fixed in zip(layers, reference, strict=True):
            assert np.array_equal(_bits(native), _bits(fixed))
        assert all(native_image is not layer for layer in layers)


def test_the_numpy_assembly_is_the_old_one():
    """The reference above against the assembly as it was (sum(), gamut fix, image, ghosts)."""
    from flaregen.render.spectrum import gamut_fix

    layers = _layers(np.random.default_rng(9), 3)
    old = [sum([layer.copy()]) for layer in layers]
    for layer in old:
        gamut_fix(layer, GAMUT_FLOOR, out=layer)
    image = old[0].copy()
    for layer in old[1:]:
        image += layer
    new_image, new_ghosts = _numpy_image_and_ghosts([layer.copy() for layer in layers], True)
    assert np.array_equal(_bits(new_image), _bits(image))
    assert np.array_equal(_bits(new_ghosts), _bits(image - old[0]))


def test_combine_layers_refuses_other_shapes():
    layers = [np.zeros((4, 5, 3), np.float32), np.zeros((4, 6, 3), np.float32)]
    with pytest.raises(ValueError, match="shape"):
        core().combine_layers(layers, GAMUT_FLOOR, np.zeros((4, 5, 3), np.float32), None,
                              False)
