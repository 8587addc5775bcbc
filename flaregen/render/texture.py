"""The iris texture: dust and scratches on the aperture, as a transmission in [0, 1].

Takes an image file (PNG or OpenEXR; its luminance, PNG values scaled to [0, 1], EXR values
clipped to [0, 1]) and/or a procedural dust count; returns the (H, W) float32 texture that
covers the square around the iris circle (row 0 at the top, +y), or None for a clean iris.
The renderer multiplies each ray's power by it at every stop crossing (ghosts show the
specks where they image the stop sharply) and the starburst diffracts through it.

PNG: every colour type and bit depth, not interlaced (:mod:`flaregen.render.png`); the
luminance is the mean of R, G and B (alpha is not used).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ImageError, OptionError
from .png import PNG_MAGIC, decode_png
from .starburst import dust_texture

__all__ = ["MAX_TEXTURE", "iris_texture", "read_texture"]

MAX_TEXTURE = 2048  # ample for a bilinear lookup; bounds the decoders' memory and time
MAX_FILE_BYTES = 64 * 1024 * 1024  # a 2048 x 2048 16-bit RGBA image is 32 MiB uncompressed
DUST_SIZE = 1024


def _png_luminance(path: Path, data: bytes) -> np.ndarray:
    samples = decode_png(data, path, MAX_TEXTURE)
    return samples[..., :3].mean(axis=-1) if samples.shape[2] >= 3 else samples[..., 0]


def read_texture(path) -> np.ndarray:
    """The transmission texture in an image file (see the module docstring)."""
    from .images import read_exr

    p = Path(path)
    if not p.is_file():
        raise ImageError(f"iris texture {p}: no such file")
    if p.stat().st_size > MAX_FILE_BYTES:
        raise ImageError(f"iris texture {p}: larger than {MAX_FILE_BYTES >> 20} MiB")
    data = p.read_bytes()
    if data.startswith(PNG_MAGIC):
        tex = _png_luminance(p, data)
    elif data.startswith(b"\x76\x2f\x31\x01"):
        rgb = read_exr(p, max_size=MAX_TEXTURE)
        if min(rgb.shape[:2]) < 2:
            raise ImageError(f"iris texture {p}: {rgb.shape[1]}x{rgb.shape[0]} pixels; "
                             f"accepted 2..{MAX_TEXTURE} each way")
        if not np.isfinite(rgb).all():
            raise ImageError(f"iris texture {p}: has NaN or infinite pixels")
        tex = np.clip(rgb.mean(axis=-1), 0.0, 1.0)
    else:
        raise ImageError(f"iris texture {p}: not a PNG or OpenEXR image")
    if not tex.max() > 0.0:
        raise ImageError(f"iris texture {p}: is black everywhere (it would block all light)")
    return tex.astype(np.float32)


def iris_texture(path=None, dust: int = 0, seed: int = 0) -> np.ndarray | None:
    """The iris texture of a render: the file's (if any) times ``dust`` procedural specks
    (and dust // 4 scratches, seeded by ``seed``) at the file's resolution or 1024 px."""
    if isinstance(dust, bool) or not isinstance(dust, int | np.integer) or not 0 <= dust <= 10000:
        raise OptionError(f"dust must be a whole number of specks in 0..10000, got {dust!r}")
    tex = None if path is None else read_texture(path)
    if dust:
        size = DUST_SIZE if tex is None else max(tex.shape)
        specks = dust_texture(size, seed=seed, specks=int(dust), scratches=int(dust) // 4)
        if tex is None:
            tex = specks.astype(np.float32)
        else:
            rows = np.linspace(0, size - 1, tex.shape[0]).round().astype(int)
            cols = np.linspace(0, size - 1, tex.shape[1]).round().astype(int)
            tex = (tex * specks[np.ix_(rows, cols)]).astype(np.float32)
    return None if tex is None else np.ascontiguousarray(tex)
