"""Contact sheets: small 8-bit tiles in rows on a dark background, labelled in a 3 x 5
bitmap font (digits and ``, . % : - ( )``), for a shot's frames and a lens's ghosts."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GLYPHS", "label", "tile_sheet"]

GAP = 4
BACKGROUND = 32
GLYPHS = {  # 3 x 5 bitmaps, rows top to bottom
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111",
    "3": "111001111001111", "4": "101101111001001", "5": "111100111001111",
    "6": "111100111101111", "7": "111001001001001", "8": "111101111101111",
    "9": "111101111001111", ",": "000000010010100", ".": "000000000000010",
    "%": "101001010100101", ":": "000010000010000", "-": "000000111000000",
    "(": "001010010010001", ")": "100010010010100", " ": "000000000000000",
}


def label(tile: np.ndarray, text: str, scale: int = 2) -> None:
    """Write ``text`` (characters of :data:`GLYPHS`) in the tile's top-left corner, white on
    a dark box; a tile too small for it stays as it is."""
    h, w = 5 * scale, (4 * len(text) - 1) * scale
    if h + 4 > tile.shape[0] or w + 4 > tile.shape[1]:
        return
    tile[:h + 4, :w + 4] = 0
    for i, ch in enumerate(text):
        bits = np.array([int(b) for b in GLYPHS[ch]], dtype=bool).reshape(5, 3)
        glyph = np.kron(bits, np.ones((scale, scale), dtype=bool))
        x0 = 2 + 4 * i * scale
        tile[2:2 + h, x0:x0 + 3 * scale][glyph] = 255


def tile_sheet(tiles: list[np.ndarray], columns: int) -> np.ndarray:
    """The (H, W, 3) uint8 sheet of ``tiles`` in rows of ``columns``, ``GAP`` pixels apart."""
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
    return sheet
