"""A render's files: the EXR (pixels x a power-of-two scale, layers, metadata) and its PNG.

Takes a :class:`~flaregen.render.driver.RenderResult`; writes what ``flaregen render`` writes
(the CLI calls :func:`save_render` through :meth:`RenderResult.save`). The stored pixels are
the deposited power times ``pixel_scale`` (:func:`~.exposure.pixel_scale`, recorded as
``flaregen_pixel_scale``); ``flaregen_exposure_ev`` is the preview's exposure *of the stored
pixels*: the PNG is the tone curve of (stored pixel x 2^EV), so a viewer that applies the
recorded exposure to the EXR shows the PNG.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..settings import OPTIONS, check_values
from .exposure import auto_exposure_ev, pixel_scale
from .images import tone_map, write_exr_layers, write_png

__all__ = ["PIXEL_UNITS", "SavedRender", "preview", "save_render"]

PIXEL_UNITS = "deposited power per pixel (light intensity 1) x pixel_scale"


@dataclass(frozen=True)
class SavedRender:
    """What :func:`save_render` wrote: the files, the stored pixels' exposure and scale, and
    the layers kept as float in a half-float file (``RGB``: the main image)."""

    exr: Path
    png: Path | None
    exposure_ev: float
    pixel_scale: float
    float_layers: tuple[str, ...] = ()

    def __repr__(self) -> str:
        floats = f", float: {','.join(self.float_layers)}" if self.float_layers else ""
        return (f"SavedRender({self.exr.name}{' + ' + self.png.name if self.png else ''}, "
                f"exposure {self.exposure_ev:+.2f} EV, scale 2^"
                f"{round(math.log2(self.pixel_scale))}{floats})")


def preview(result, exposure_ev: float | None = None) -> np.ndarray:
    """The 8-bit sRGB preview of ``result`` at ``exposure_ev`` (of the power, display = power
    x 2^EV; default automatic: the ghosts visible, the light blown out)."""
    if exposure_ev is None:
        exposure_ev = auto_exposure_ev(result.image, result.ghost_image)
    return tone_map(result.image, 2.0 ** exposure_ev)


def save_render(result, path: str | Path, png: str | Path | bool = True, *,
                half: bool = OPTIONS["half"].default,
                compression: str = OPTIONS["compression"].default,
                colorspace: str = OPTIONS["colorspace"].default,
                exposure: float | None = OPTIONS["exposure"].default,
                scale: float | None = None, metadata: dict | None = None) -> SavedRender:
    """Write ``result`` as an EXR at ``path`` and its preview PNG (``png``: True for the EXR's
    name with ``.png``, a path, or False for none).

    ``exposure``: the preview's EV for the stored pixels (None: automatic); ``scale``: the
    pixel scale (None: :func:`~.exposure.pixel_scale`, the ghosts' peak near 1); ``half``,
    ``compression``, ``colorspace``: as :func:`~.images.write_exr`; ``metadata``: more
    ``flaregen_*`` attributes."""
    check_values({"half": half, "compression": compression, "colorspace": colorspace,
                  "exposure": exposure})
    out = Path(path)
    scale = pixel_scale(result.image, result.ghost_image) if scale is None else scale
    shift = math.log2(scale)
    ev = (auto_exposure_ev(result.image, result.ghost_image) - shift if exposure is None
          else float(exposure))
    stored = {**result.metadata, **(metadata or {}), "pixel_scale": scale, "exposure_ev": ev,
              "pixel_units": PIXEL_UNITS}
    image = result.image * np.float32(scale)
    layers = {name: layer * np.float32(scale) for name, layer in result.layers.items()}
    png_path = None if not png else out.with_suffix(".png") if png is True else Path(png)
    # the EXR's compression runs outside the GIL: the preview is tone-mapped and written
    # meanwhile (0.2 s of a warm default render's 1920 px)
    with ThreadPoolExecutor(1) as pool:
        exr = pool.submit(write_exr_layers, out, image, stored, layers, half, compression,
                          colorspace)
        if png_path is not None:
            write_png(png_path, preview(result, ev + shift))
        types = exr.result()
    floats = tuple(k for k, t in types.items() if t == "float") if half else ()
    return SavedRender(out, png_path, ev, scale, floats)

