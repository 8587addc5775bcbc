"""The contact sheet of a shot: every Nth frame as a small tile, one exposure for all.

Takes frame EXRs (read back from disk) and an exposure; returns a PNG of tiles in rows, each
tile the frame averaged down by a whole factor (in linear light, before the tone curve) and
tone-mapped with the same exposure, so brightness changes along the shot stay visible, and
labelled with its frame number in a small bitmap font.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..render.images import read_exr, tone_map, write_png
from ..render.sheet import label, tile_sheet

__all__ = ["contact_sheet", "downsample"]


def downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Average ``factor`` x ``factor`` blocks (the image cropped to whole blocks)."""
    if factor <= 1:
        return image
    h, w = (image.shape[0] // factor) * factor, (image.shape[1] // factor) * factor
    blocks = image[:h, :w].reshape(h // factor, factor, w // factor, factor, 3)
    return blocks.mean(axis=(1, 3))


def contact_sheet(frames: list[tuple[int, Path]], out: Path, exposure_ev: float,
                  columns: int = 6, tile_width: int = 240) -> Path:
    """Write the contact sheet of ``frames`` ((number, EXR path) pairs) to ``out``;
    ``exposure_ev`` is of the stored pixels (as the frames' ``flaregen_exposure_ev``)."""
    tiles = []
    for number, path in frames:
        image = read_exr(path)
        small = downsample(image, max(1, math.ceil(image.shape[1] / tile_width)))
        tile = tone_map(small, 2.0 ** exposure_ev)
        label(tile, str(number))
        tiles.append(tile)
    sheet = tile_sheet(tiles, columns)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_png(out, sheet)
