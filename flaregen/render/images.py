"""Images in and out: OpenEXR (linear float RGB with metadata) and a tone-mapped PNG preview.

OpenEXR (PyPI ``OpenEXR`` 3.x) takes C-contiguous float32 arrays only (it ignores strides), so
every array is made contiguous first, and channels are copied out inside the ``with``. The
PNG writer is a few lines of zlib: 8-bit sRGB, one filter byte per row.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import ImageError

__all__ = ["read_exr", "read_exr_header", "tone_map", "write_exr", "write_png"]


def write_exr(path: str | Path, image: np.ndarray, metadata: dict[str, str] | None = None) -> Path:
    """Write an (H, W, 3) image as a ZIP-compressed float32 RGB EXR with string attributes."""
    import OpenEXR

    arr = np.ascontiguousarray(image, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ImageError(f"write_exr needs an (H, W, 3) image, got {arr.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for key, value in (metadata or {}).items():
        header[f"flaregen_{key}"] = str(value)
    out = Path(path)
    tmp = out.with_name(out.name + ".tmp.exr")
    try:
        with OpenEXR.File(header, {"RGB": arr}) as f:
            f.write(str(tmp))
        tmp.replace(out)
    except (OSError, RuntimeError) as exc:
        tmp.unlink(missing_ok=True)
        raise ImageError(f"{out}: cannot write EXR: {exc}") from None
    return out


def _open(path: str | Path):
    import OpenEXR

    p = Path(path)
    if not p.is_file():
        raise ImageError(f"{p}: no such image file")
    try:
        return OpenEXR.File(str(p))
    except (RuntimeError, OSError) as exc:
        raise ImageError(f"{p}: not a readable OpenEXR image ({exc})") from None


def read_exr(path: str | Path) -> np.ndarray:
    """Read an EXR as an (H, W, 3) float32 array (RGB, RGBA or single-channel Y)."""
    with _open(path) as f:
        channels = f.channels()
        names = set(channels)
        if "RGB" in names:
            pixels = np.array(channels["RGB"].pixels, dtype=np.float32, copy=True)
        elif "RGBA" in names:
            pixels = np.array(channels["RGBA"].pixels[..., :3], dtype=np.float32, copy=True)
        elif {"R", "G", "B"} <= names:
            pixels = np.stack([np.array(channels[c].pixels, dtype=np.float32)
                               for c in "RGB"], axis=-1)
        elif "Y" in names:
            y = np.array(channels["Y"].pixels, dtype=np.float32)
            pixels = np.repeat(y[..., None], 3, axis=-1)
        else:
            raise ImageError(f"{path}: EXR has channels {sorted(names)}; need RGB, RGBA or Y")
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ImageError(f"{path}: unexpected pixel array shape {pixels.shape}")
    return pixels


def read_exr_header(path: str | Path) -> dict:
    """The EXR header; flaregen's own attributes are under keys ``flaregen_*``."""
    with _open(path) as f:
        return dict(f.header())


def tone_map(image: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """8-bit sRGB preview: exposure (default: the 99.9th percentile of non-zero luminance
    maps to 1), Reinhard x / (1 + x), sRGB encoding."""
    img = np.maximum(np.asarray(image, dtype=np.float32), 0.0)
    if exposure is None:
        lum = img.mean(axis=-1)
        nonzero = lum[lum > 0]
        exposure = 1.0 / float(np.percentile(nonzero, 99.9)) if nonzero.size else 1.0
    x = img * np.float32(exposure)
    x /= 1.0 + x
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, np.float32(1 / 2.4)) - 0.055)
    return np.clip(np.rint(srgb * 255.0), 0, 255).astype(np.uint8)


def write_png(path: str | Path, rgb8: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG."""
    arr = np.ascontiguousarray(rgb8, dtype=np.uint8)
    h, w, _ = arr.shape
    raw = b"".join(b"\x00" + arr[row].tobytes() for row in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    out = Path(path)
    try:
        out.write_bytes(png)
    except OSError as exc:
        raise ImageError(f"{out}: cannot write PNG: {exc}") from None
    return out
