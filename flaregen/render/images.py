"""Images in and out: OpenEXR (linear float RGB with metadata) and a tone-mapped PNG preview.

OpenEXR (PyPI ``OpenEXR`` 3.x) takes C-contiguous float32 arrays only (it ignores strides), so
every array is made contiguous first, and channels are copied out inside the ``with``. The
PNG writer is a few lines of zlib: 8-bit sRGB, one filter byte per row.
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import ImageError

__all__ = ["CHROMATICITIES", "filmic", "read_exr", "read_exr_header", "read_exr_layers", "tone_map",
           "write_exr", "write_png"]


CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)  # Rec.709 / sRGB, D65
HALF_MAX = 65504.0


def _header_value(value):
    """Numbers stay numbers (float or int attributes); anything else becomes a string."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int | np.integer):
        return int(value) if -2**31 <= value < 2**31 else float(value)
    if isinstance(value, float | np.floating):
        return float(value)
    return str(value)


def _pixels(image, half: bool, name: str) -> tuple[np.ndarray, int]:
    arr = np.ascontiguousarray(image, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ImageError(f"write_exr needs (H, W, 3) images, got {arr.shape} for {name}")
    if not half:
        return arr, 0
    clipped = int(np.count_nonzero(np.abs(arr) > HALF_MAX))
    return np.ascontiguousarray(np.clip(arr, -HALF_MAX, HALF_MAX).astype(np.float16)), clipped


def write_exr(path: str | Path, image: np.ndarray, metadata: dict | None = None,
              layers: dict[str, np.ndarray] | None = None, half: bool = False) -> Path:
    """Write an (H, W, 3) image (and named layers, as ``name.R/G/B`` channels) as a
    ZIP-compressed EXR: float32, or half floats with ``half`` (values beyond the half range
    are clipped, and the count recorded). Linear Rec.709 primaries, D65 (the
    ``chromaticities`` attribute); metadata as ``flaregen_*`` attributes, numbers as numbers.
    The file appears atomically (written beside it, then renamed)."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "chromaticities": CHROMATICITIES}
    channels, clipped = {}, 0
    arr, n = _pixels(image, half, "the image")
    channels["RGB"], clipped = arr, clipped + n
    for name, layer in (layers or {}).items():
        arr, n = _pixels(layer, half, f"layer {name!r}")
        channels[f"{name}.RGB"], clipped = arr, clipped + n
    for key, value in (metadata or {}).items():
        header[f"flaregen_{key}"] = _header_value(value)
    if half:
        header["flaregen_half_clipped_values"] = clipped
    out = Path(path)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    # compress line blocks in parallel while writing; reading stays single-threaded (OpenEXR
    # 3.x was seen to crash reading a malformed file after the pool was enabled)
    OpenEXR.set_global_thread_count(os.cpu_count() or 1)
    try:
        with OpenEXR.File(header, channels) as f:
            f.write(str(tmp))
        tmp.replace(out)
    except (OSError, RuntimeError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ImageError(f"{out}: cannot write EXR: {exc}") from None
    finally:
        OpenEXR.set_global_thread_count(0)
    return out


def read_exr_layers(path: str | Path) -> dict[str, np.ndarray]:
    """Every RGB layer of an EXR by name (``""`` for the unnamed main image), float32."""
    with _open(path) as f:
        out = {}
        for name, channel in f.channels().items():
            if name == "RGB" or name.endswith(".RGB"):
                out[name[:-4].rstrip(".")] = np.array(channel.pixels, dtype=np.float32,
                                                      copy=True)
    return out


def _open(path: str | Path):
    import OpenEXR

    p = Path(path)
    if not p.is_file():
        raise ImageError(f"{p}: no such image file")
    with open(p, "rb") as handle:
        if handle.read(4) != b"\x76\x2f\x31\x01":  # the OpenEXR magic number
            raise ImageError(f"{p}: not a readable OpenEXR image (no OpenEXR header)")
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


def filmic(x: np.ndarray) -> np.ndarray:
    """The filmic tone curve (Narkowicz's fit of the ACES reference rendering transform):
    a toe that keeps faint light dark and a shoulder that rolls highlights off to white."""
    return np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)


def tone_map(image: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """8-bit sRGB preview: ``image * exposure`` (default: the 99.9th percentile of non-zero
    luminance maps to 1), the :func:`filmic` curve, sRGB encoding. Zero stays black."""
    img = np.maximum(np.asarray(image, dtype=np.float32), 0.0)
    if exposure is None:
        lum = img.mean(axis=-1)
        nonzero = lum[lum > 0]
        exposure = 1.0 / float(np.percentile(nonzero, 99.9)) if nonzero.size else 1.0
    x = filmic(img * np.float32(exposure))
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
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(png)
        tmp.replace(out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ImageError(f"{out}: cannot write PNG: {exc}") from None
    return out
