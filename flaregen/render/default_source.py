"""The bundled HDR source: a small bright yellowish spot off-axis on black, like the seed's
Figure 7.

``data/default_source.exr`` (192 x 108, for the default 16:9 sensor) is what
:func:`make_default_source` returns for that shape; for a sensor of another shape the same
spot is synthesised at that shape.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

from ..lens.model import Lens

__all__ = ["DEFAULT_SOURCE_WIDTH", "default_source", "make_default_source"]

DEFAULT_SOURCE_WIDTH = 192
SPOT_CENTRE = (0.68, 0.32)       # fraction of the width and height from the top-left corner
SPOT_SIGMA_PX = 1.2
SPOT_RGB = (1.0, 0.85, 0.45)     # yellowish
SPOT_PEAK = 50.0                 # HDR: far above display white


def make_default_source(width: int = DEFAULT_SOURCE_WIDTH, height: int = 108) -> np.ndarray:
    """The spot image at a given size, (height, width, 3) float32."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64) + 0.5
    cx, cy = SPOT_CENTRE[0] * width, SPOT_CENTRE[1] * height
    spot = np.exp(-0.5 * ((xx - cx) ** 2 + (yy - cy) ** 2) / SPOT_SIGMA_PX**2)
    spot[spot < 1e-4] = 0.0
    image = spot[..., None] * np.array(SPOT_RGB) * SPOT_PEAK
    return image.astype(np.float32)


def default_source(lens: Lens) -> np.ndarray:
    """The bundled source for ``lens``'s sensor shape."""
    height = round(DEFAULT_SOURCE_WIDTH * lens.sensor.height_px / lens.sensor.width_px)
    if height == 108:
        from .images import read_exr
        path = resources.files("flaregen.render").joinpath("data/default_source.exr")
        with resources.as_file(path) as real:
            return read_exr(real)
    return make_default_source(DEFAULT_SOURCE_WIDTH, height)
