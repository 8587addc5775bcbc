"""Default scenes: the seed's bundled HDR spot for the seed's doublet, a point light otherwise.

The bundled source is a small bright yellowish spot off-axis on black, like the seed's
Figure 7; :func:`default_scene_source` gives it for the bundled doublet (the seed's scene)
and :data:`DEFAULT_LIGHT` for every other lens.

``data/default_source.exr`` (192 x 108, for the default 16:9 sensor) is what
:func:`make_default_source` returns for that shape; for a sensor of another shape the same
spot is synthesised at that shape.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

from ..lens.model import Lens
from .scene import PointLight

# A light in the upper right of the frame, inside the field of every bundled lens: its
# ghosts spread along the line through the image centre, as in a photograph.
DEFAULT_LIGHT = PointLight(5.0, 2.5, 1.0)

# The scene of a bare `flaregen render`: a coated double Gauss stopped down to f/11 with a
# six-blade iris, so that its ghosts are distinct iris-shaped patches (at f/2 every ghost
# of this lens spreads over the whole frame), lit by DEFAULT_LIGHT. Options given on the
# command line override these; naming a lens (--lens) renders that lens as its file says.
DEFAULT_SCENE = {"lens": "double-gauss", "fstop": 11.0, "blades": 6, "coating": "mixed",
                 "starburst": 1e-3, "degree": 5}

__all__ = ["DEFAULT_LIGHT", "DEFAULT_SCENE", "DEFAULT_SOURCE_WIDTH", "default_scene_source",
           "default_source", "make_default_source"]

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


def default_scene_source(lens: Lens):
    """The source of a render that names none: the bundled spot for the bundled doublet (the
    seed's scene), else :data:`DEFAULT_LIGHT` (kept inside the lens's field)."""
    if lens.source == "doublet (bundled)":
        return default_source(lens)
    import math

    light = DEFAULT_LIGHT
    reach = math.degrees(math.atan(math.hypot(math.tan(math.radians(light.theta_x_deg)),
                                              math.tan(math.radians(light.theta_y_deg)))))
    if reach > 0.8 * lens.field_angle_deg:
        shrink = 0.8 * lens.field_angle_deg / reach
        light = PointLight(light.theta_x_deg * shrink, light.theta_y_deg * shrink,
                           light.intensity)
    return light
