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

__all__ = ["contact_sheet", "downsample"]

GAP = 4
BACKGROUND = 32
_DIGITS = {  # 3 x 5 bitmaps, rows top to bottom
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111",
    "3": "111001111001111", "4": "101101111001001", "5": "111100111001111",
    "6": "111100111101111", "7": "111001001001001", "8": "111101111101111",
    "9": "111101111001111",
}


def downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Average ``factor`` x ``factor`` blocks (the image cropped to whole blocks)."""
    if factor <= 1:
        return image
    h, w = (image.shape[0] // factor) * factor, (image.shape[1] // factor) * factor
    blocks = image[:h, :w].reshape(h // factor, factor, w // factor, factor, 3)
    return blocks.mean(axis=(1, 3))


def _label(tile: np.ndarray, text: str, scale: int = 2) -> None:
    """Write ``text`` (digits) in the tile's top-left corner, white on a dark box."""
    h, w = 5 * scale, (4 * len(text) - 1) * scale
    if h + 4 > tile.shape[0] or w + 4 > tile.shape[1]:
        return
    tile[:h + 4, :w + 4] = 0
    for i, ch in enumerate(text):
        bits = np.array([int(b) for b in _DIGITS[ch]], dtype=bool).reshape(5, 3)
        glyph = np.kron(bits, np.ones((scale, scale), dtype=bool))
        x0 = 2 + 4 * i * scale
        tile[2:2 + h, x0:x0 + 3 * scale][glyph] = 255


def contact_sheet(frames: list[tuple[int, Path]], out: Path, exposure_ev: float,
                  columns: int = 6, tile_width: int = 240) -> Path:
    """Write the contact sheet of ``frames`` ((number, EXR path) pairs) to ``out``;
    ``exposure_ev`` is of the stored pixels (as the frames' ``flaregen_exposure_ev``)."""
    tiles = []
    for number, path in frames:
        image = read_exr(path)
        small = downsample(image, max(1, math.ceil(image.shape[1] / tile_width)))
        tile = tone_map(small, 2.0 ** exposure_ev)
        _label(tile, str(number))
        tiles.append(tile)
    th = max(t.shape[0] for t in tiles)
    tw = max(t.shape[1] for t in tiles)
    cols = min(columns, len(tiles))
    rows = math.ceil(len(tiles) / cols)
    sheet = np.full((rows * th + (rows + 1) * GAP, cols * tw + (cols + 1) * GAP, 3),
                    BACKGROUND, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        y, x = GAP + r * (th + GAP), GAP + c * (tw + GAP)
        sheet[y:y + tile.shape[0], x:x + tile.shape[1]] = tile
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_png(out, sheet)
