"""The iris texture: dust and scratches on the aperture, as a transmission in [0, 1].

Takes an image file (PNG or OpenEXR; its luminance, PNG values scaled to [0, 1], EXR values
clipped to [0, 1]) and/or a procedural dust count; returns the (H, W) float32 texture that
covers the square around the iris circle (row 0 at the top, +y), or None for a clean iris.
The renderer multiplies each ray's power by it at every stop crossing (ghosts show the
specks where they image the stop sharply) and the starburst diffracts through it.

PNG: 8- or 16-bit greyscale, grey+alpha, RGB or RGBA, non-interlaced (the PNG specification,
W3C Recommendation 2003, sections 7-9: zlib stream of filtered scanlines; the five filter
types are undone here). Palette and interlaced images are refused with a clear error.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import ImageError, OptionError
from .starburst import dust_texture

__all__ = ["MAX_TEXTURE", "iris_texture", "read_texture"]

MAX_TEXTURE = 2048  # ample for a bilinear lookup; bounds the PNG decoder's per-byte filters
MAX_FILE_BYTES = 256 * 1024 * 1024
DUST_SIZE = 1024
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # colour type -> samples per pixel


def _chunks(data: bytes, name: Path):
    pos = len(_PNG_MAGIC)
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if len(body) != length:
            raise ImageError(f"{name}: truncated PNG chunk {kind!r}")
        yield kind, body
        pos += 12 + length
        if kind == b"IEND":
            return
    raise ImageError(f"{name}: PNG ends without an IEND chunk (truncated file)")


def _unfilter(raw: bytes, height: int, stride: int, bpp: int, name: Path) -> np.ndarray:
    if len(raw) != height * (stride + 1):
        raise ImageError(f"{name}: PNG image data has {len(raw)} bytes, expected "
                         f"{height * (stride + 1)}")
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride + 1)
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(height):
        kind, line = rows[y, 0], rows[y, 1:].astype(np.int32)
        if kind == 0:
            cur = line
        elif kind == 2:
            cur = (line + prev) & 0xFF
        elif kind in (1, 3, 4):  # these depend on the reconstructed left neighbour
            cur = np.zeros(stride, dtype=np.int32)
            for x in range(stride):
                a = cur[x - bpp] if x >= bpp else 0
                b = prev[x]
                if kind == 1:
                    pred = a
                elif kind == 3:
                    pred = (a + b) >> 1
                else:
                    c = prev[x - bpp] if x >= bpp else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (line[x] + pred) & 0xFF
        else:
            raise ImageError(f"{name}: PNG row {y} has unknown filter type {kind}")
        out[y] = cur
        prev = cur
    return out


def _read_png(path: Path, data: bytes) -> np.ndarray:
    header, idat = None, []
    for kind, body in _chunks(data, path):
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
    if header is None:
        raise ImageError(f"{path}: PNG has no IHDR header")
    width, height, depth, colour, _, _, interlace = header
    if colour not in _CHANNELS or depth not in (8, 16) or interlace != 0:
        raise ImageError(f"{path}: PNG colour type {colour}, bit depth {depth}, interlace "
                         f"{interlace} not supported; accepted: 8- or 16-bit grey, grey+alpha, "
                         "RGB or RGBA, not interlaced")
    if not (2 <= width <= MAX_TEXTURE and 2 <= height <= MAX_TEXTURE):
        raise ImageError(f"{path}: a {width}x{height} texture; accepted 2..{MAX_TEXTURE} "
                         "pixels each way")
    channels, size = _CHANNELS[colour], depth // 8
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as exc:
        raise ImageError(f"{path}: damaged PNG image data ({exc})") from None
    rows = _unfilter(raw, height, width * channels * size, channels * size, path)
    values = (rows.view(">u2") if size == 2 else rows).reshape(height, width, channels)
    values = values.astype(np.float64) / (65535.0 if size == 2 else 255.0)
    colour_part = values[..., :3] if channels >= 3 else values[..., :1]
    return colour_part.mean(axis=-1) if channels >= 3 else colour_part[..., 0]


def read_texture(path) -> np.ndarray:
    """The transmission texture in an image file (see the module docstring)."""
    from .images import read_exr

    p = Path(path)
    if not p.is_file():
        raise ImageError(f"iris texture {p}: no such file")
    if p.stat().st_size > MAX_FILE_BYTES:
        raise ImageError(f"iris texture {p}: larger than {MAX_FILE_BYTES >> 20} MiB")
    data = p.read_bytes()
    if data.startswith(_PNG_MAGIC):
        tex = _read_png(p, data)
    elif data.startswith(b"\x76\x2f\x31\x01"):
        rgb = read_exr(p)
        if not (min(rgb.shape[:2]) >= 2 and max(rgb.shape[:2]) <= MAX_TEXTURE):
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
