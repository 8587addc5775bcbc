"""Starbursts: each point light's iris diffraction pattern, added to a pass's primary layer
at the light's primary image (part of the outputs stage)."""

from __future__ import annotations

import numpy as np

from ...build.core import core
from ...lens.adjust import pupil_radius
from ...lens.model import Lens
from ...trace import trace
from ..array_cache import cached_array
from ..plan import RenderPlan
from ..scene import Emitters
from ..starburst import place, sensor_to_pixel, starburst
from .values import RenderSettings

__all__ = ["STARBURST_SIZE", "add_starbursts"]

STARBURST_SIZE = 511


def add_starbursts(image: np.ndarray, lens: Lens, emitters: Emitters, plan: RenderPlan,
                   settings: RenderSettings, wls: np.ndarray) -> None:
    """Add each point light's starburst (the iris's Fraunhofer pattern, a ``starburst``
    fraction of the light's power) at the light's primary image, found by the exact chief
    ray (from the centre of the entrance plane, at 550 nm). Image sources get none."""
    if not np.all(emitters.jitter == 0):
        return
    g = plan.grid
    for e in range(emitters.count):
        d = emitters.directions[e]
        chief = trace(lens, np.array([[0.0, 0.0, d[0], d[1]]]), 550.0, clip=False).rays[0]
        if not np.all(np.isfinite(chief[:2])):
            continue
        burst, gain = _burst(lens, plan, settings, wls, plan.spectra[e] * emitters.cos_in[e])
        x, y = sensor_to_pixel(chief[0], chief[1], g.width, g.height, g.pixel_mm)
        _place(image, burst, gain, x, y, plan.threads)


def _place(image: np.ndarray, burst: np.ndarray, gain: np.float32, x, y,
           threads: int = 1) -> None:
    """:func:`~..starburst.place` of ``burst * gain`` at ``x, y`` (float64, as the chief
    ray's pixel comes); natively for a float32 image (bit for bit, without the temporary
    arrays, its rows shared by ``threads``: a 960 px frame's 5 ms in 1.6 on one thread)."""
    if image.dtype == np.float32 and image.flags.c_contiguous and image.flags.writeable:
        core().place_burst(image, burst, gain, x, y, threads)
    else:
        place(image, burst * gain, x, y)


def _burst(lens: Lens, plan: RenderPlan, settings: RenderSettings, wls: np.ndarray,
           spectrum: np.ndarray) -> tuple[np.ndarray, np.float32]:
    """One light's starburst as a float32 pattern and its gain: the pattern of its
    spectrum's shape (from the array cache: computed once per iris and colour) and its power
    (a pattern is linear in it)."""
    args = (STARBURST_SIZE, settings.blades, 2.0 * pupil_radius(lens), abs(lens.efl),
            plan.grid.pixel_mm, wls, plan.rgb)
    options = {"rotation_deg": settings.iris_rotation_deg, "texture": plan.texture}
    norm = float(np.abs(spectrum).sum())
    if not norm > 0.0:
        return starburst(*args, spectrum, settings.starburst, **options).astype(np.float32), \
            np.float32(1.0)
    shape = np.round(spectrum / norm, 12)
    inputs = (*args, shape, settings.starburst, settings.iris_rotation_deg, plan.texture)
    burst = cached_array("starburst", inputs,
                         lambda: starburst(*args, shape, settings.starburst, **options),
                         ("render/starburst.py",), np.float32)
    return burst, np.float32(norm)
