"""Images in and out: OpenEXR (linear float RGB with metadata) and a tone-mapped PNG preview.

OpenEXR (PyPI ``OpenEXR`` 3.4 or later: 3.3 cannot read a header alone) takes C-contiguous
float32 or float16 arrays only (it ignores strides), so
every array is made contiguous first, and channels are copied out inside the ``with``. The
PNG writer is a few lines of zlib: 8-bit sRGB, one filter byte per row.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import sys
import tempfile
import threading
import zlib
from pathlib import Path

import numpy as np

from ..errors import ImageError
from ..settings import COMPRESSIONS
from .colorspace import COLORSPACES
from .exr_zip import zip_level

__all__ = ["CHROMATICITIES", "COMPRESSIONS", "encode_png", "exr_layout", "filmic", "half_holds",
           "read_exr", "read_exr_header", "read_exr_layers", "tone_map", "write_exr",
           "write_exr_layers", "write_png"]


CHROMATICITIES = COLORSPACES["rec709"]  # the renderer's primaries: Rec.709 / sRGB, D65
HALF_MAX = 65504.0
HALF_ENERGY = 1e-3  # a layer goes out as half floats if they keep its energy to this fraction
HALF_FAINT = 1e-3   # ... and every pixel above this fraction of its peak stays non-zero
MAIN = "RGB"  # the name of the main image in :func:`exr_layout`


def _header_value(value):
    """Numbers stay numbers (float or int attributes); anything else becomes a string."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int | np.integer):
        return int(value) if -2**31 <= value < 2**31 else float(value)
    if isinstance(value, float | np.floating):
        return float(value)
    return str(value)


def _rgb(image, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(image, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ImageError(f"write_exr needs (H, W, 3) images, got {arr.shape} for {name}")
    return arr


def half_holds(image: np.ndarray) -> bool:
    """Whether half floats hold ``image``: its peak within 65504, its energy (sum of
    |values|) kept to :data:`HALF_ENERGY` and every pixel above :data:`HALF_FAINT` of its
    peak non-zero."""
    arr = np.asarray(image, dtype=np.float32)
    peak = float(np.max(np.abs(arr))) if arr.size else 0.0
    if not peak <= HALF_MAX:
        return False
    half = arr.astype(np.float16).astype(np.float64)
    energy = float(np.abs(arr).sum(dtype=np.float64))
    if abs(float(np.abs(half).sum()) - energy) > HALF_ENERGY * energy:
        return False
    return not np.any((np.abs(arr) > HALF_FAINT * peak) & (half == 0.0))


def exr_layout(image: np.ndarray, layers: dict | None, half: bool) -> dict[str, str]:
    """Each layer's pixel type in the file (``half`` or ``float``; the main image under
    :data:`MAIN`): with ``half``, half floats for every layer they hold
    (:func:`half_holds`), float for the others; else float throughout."""
    named = {MAIN: image, **(layers or {})}
    return {name: "half" if half and half_holds(layer) else "float"
            for name, layer in named.items()}


def write_exr(path: str | Path, image: np.ndarray, metadata: dict | None = None,
              layers: dict[str, np.ndarray] | None = None, half: bool = False,
              compression: str = "zip", colorspace: str = "rec709") -> Path:
    """Write an EXR (see :func:`write_exr_layers`); returns its path."""
    write_exr_layers(path, image, metadata, layers, half, compression, colorspace)
    return Path(path)


def write_exr_layers(path: str | Path, image: np.ndarray, metadata: dict | None = None,
                     layers: dict[str, np.ndarray] | None = None, half: bool = False,
                     compression: str = "zip", colorspace: str = "rec709") -> dict[str, str]:
    """Write an (H, W, 3) linear Rec.709 image (and named layers) as an EXR.

    Channels: ``R, G, B`` for the image and ``name.R, name.G, name.B`` for each layer (the
    layer.channel convention of compositing software). Pixels are float32, or with ``half``
    half floats for every layer that half floats hold (:func:`exr_layout`; the others stay
    float and are listed in ``flaregen_float_layers``). ``compression``: one of
    :data:`COMPRESSIONS`; ``colorspace``: ``rec709`` or ``acescg`` (pixels converted, the
    ``chromaticities`` attribute set to match; ``zip`` at deflate level
    :data:`~.exr_zip.ZIP_LEVEL`). Metadata become ``flaregen_*`` attributes
    (a key already so named keeps its name), numbers as numbers. The file appears
    atomically (written beside it, then renamed). Returns each layer's pixel type."""
    import OpenEXR

    from .colorspace import chromaticities, to_colorspace

    if compression not in COMPRESSIONS:
        raise ImageError(f"EXR compression {compression!r}; accepted: {', '.join(COMPRESSIONS)}")
    codes = {"zip": OpenEXR.ZIP_COMPRESSION, "piz": OpenEXR.PIZ_COMPRESSION,
             "dwaa": OpenEXR.DWAA_COMPRESSION, "none": OpenEXR.NO_COMPRESSION}
    header = {"compression": codes[compression], "type": OpenEXR.scanlineimage,
              "chromaticities": chromaticities(colorspace)}
    named = {MAIN: _rgb(image, "the image")}
    for name, layer in (layers or {}).items():
        if not name or name == MAIN or "." in name:
            raise ImageError(f"EXR layer name {name!r}: give a non-empty name without dots, "
                             f"not {MAIN!r}")
        named[name] = _rgb(layer, f"layer {name!r}")
    named = {name: to_colorspace(arr, colorspace) for name, arr in named.items()}
    types = exr_layout(named[MAIN], {k: v for k, v in named.items() if k != MAIN}, half)
    channels = {name: np.ascontiguousarray(arr.astype(np.float16) if types[name] == "half"
                                           else arr) for name, arr in named.items()}
    for key, value in (metadata or {}).items():
        header[key if key.startswith("flaregen_") else f"flaregen_{key}"] = _header_value(value)
    header["flaregen_colorspace"] = colorspace
    if half:
        header["flaregen_float_layers"] = ",".join(k for k, t in types.items() if t == "float")
    out = Path(path)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    # compress line blocks in parallel while writing where the binding can (3.5 and later);
    # reading stays single-threaded (OpenEXR 3.x was seen to crash reading a malformed file
    # after the pool was enabled)
    threads = getattr(OpenEXR, "set_global_thread_count", lambda count: None)
    threads(os.cpu_count() or 1)
    try:
        with OpenEXR.File(header, channels) as f, zip_level(OpenEXR):
            f.write(str(tmp))
        tmp.replace(out)
    except (OSError, RuntimeError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ImageError(f"{out}: cannot write EXR: {exc}") from None
    finally:
        threads(0)
    return types


MAX_EXR_PIXELS = 1 << 26  # 64 Mpixel (an 8K frame is 35): bounds what a header can claim
_READ_ERRORS = (RuntimeError, OSError, ValueError, TypeError, KeyError, IndexError,
                MemoryError, SystemError)  # what the binding raises on a malformed file


class _Captured:
    """Holds what the binding prints while active: the C library's error handler writes to
    file descriptor 2, the binding's warnings to ``sys.stdout``; :meth:`reason` puts their
    last line into the ImageError instead. One at a time (a lock), since file descriptor 2
    belongs to the whole process."""

    _lock = threading.Lock()

    def __init__(self, name: str):
        self.name = name

    def __enter__(self):
        self._lock.acquire()
        sys.stderr.flush()
        self._file = tempfile.TemporaryFile()
        self._saved = os.dup(2)
        os.dup2(self._file.fileno(), 2)
        self._stdout = contextlib.redirect_stdout(io.StringIO())
        self._printed = self._stdout.__enter__()
        return self

    def reason(self, exc: BaseException) -> str:
        sys.stderr.flush()
        self._file.seek(0)
        text = self._printed.getvalue() + self._file.read(4096).decode("utf-8", "replace")
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        if not lines:
            return str(exc)
        last = lines[-1].rsplit(" - ", 1)[-1]  # the binding's "Warning: ... - reason"
        return last.split(": ", 1)[1] if last.startswith(self.name + ": ") else last

    def __exit__(self, *exc):
        self._stdout.__exit__(*exc)
        sys.stderr.flush()
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.close()
        self._lock.release()
        return False


def _size(header: dict) -> tuple[int, int]:
    lo, hi = header["dataWindow"]
    return int(hi[0]) - int(lo[0]) + 1, int(hi[1]) - int(lo[1]) + 1


def _load(path: str | Path, max_size: int | None = None):
    """(header, {channel name: array}) of an EXR's first part; ImageError naming the file
    for anything the binding cannot read, and for a data window above ``max_size`` pixels
    each way or :data:`MAX_EXR_PIXELS` in all (checked before any pixel is read)."""
    import OpenEXR

    p = Path(path)
    if not p.is_file():
        raise ImageError(f"{p}: no such image file")
    with open(p, "rb") as handle:
        if handle.read(4) != b"\x76\x2f\x31\x01":  # the OpenEXR magic number
            raise ImageError(f"{p}: not a readable OpenEXR image (no OpenEXR header)")
    with _Captured(str(p)) as said:
        try:
            with OpenEXR.File(str(p), header_only=True) as f:
                header = dict(f.header())
            width, height = _size(header)
        except _READ_ERRORS as exc:
            raise ImageError(f"{p}: not a readable OpenEXR image: {said.reason(exc)}") \
                from None
        limit = max_size or MAX_EXR_PIXELS
        if not (1 <= width <= limit and 1 <= height <= limit
                and width * height <= MAX_EXR_PIXELS):
            each = f"{limit} pixels each way and " if max_size else ""
            raise ImageError(f"{p}: a {width}x{height} EXR image; accepted up to {each}"
                             f"{MAX_EXR_PIXELS} pixels in all")
        try:
            with OpenEXR.File(str(p)) as f:
                channels = {name: np.array(ch.pixels, dtype=np.float32, copy=True)
                            for name, ch in f.channels().items()}
        except _READ_ERRORS as exc:
            raise ImageError(f"{p}: not a readable OpenEXR image: {said.reason(exc)}") \
                from None
    for name, array in channels.items():
        if array.shape[:2] != (height, width):
            raise ImageError(f"{p}: EXR channel {name!r} has shape {array.shape}, not the data "
                             f"window's {height}x{width}")
    return header, channels


def read_exr_layers(path: str | Path) -> dict[str, np.ndarray]:
    """Every RGB layer of an EXR by name (``""`` for the main image, channels ``R, G, B``;
    ``name`` for channels ``name.R, name.G, name.B``), float32."""
    _, channels = _load(path)
    return {"" if name == "RGB" else name: array for name, array in channels.items()
            if array.ndim == 3 and array.shape[2] == 3 and not name.endswith(".RGB")}


def read_exr(path: str | Path, max_size: int | None = None) -> np.ndarray:
    """Read an EXR as an (H, W, 3) float32 array (RGB, RGBA or single-channel Y); at most
    ``max_size`` pixels each way if given."""
    _, channels = _load(path, max_size=max_size)
    names = set(channels)
    if "RGB" in names:
        pixels = channels["RGB"]
    elif "RGBA" in names:
        pixels = np.ascontiguousarray(channels["RGBA"][..., :3])
    elif {"R", "G", "B"} <= names:
        pixels = np.stack([channels[c] for c in "RGB"], axis=-1)
    elif "Y" in names:
        pixels = np.repeat(channels["Y"][..., None], 3, axis=-1)
    else:
        raise ImageError(f"{path}: EXR has channels {sorted(names)}; need RGB, RGBA or Y")
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ImageError(f"{path}: unexpected pixel array shape {pixels.shape}")
    return pixels


def read_exr_header(path: str | Path) -> dict:
    """The EXR header; flaregen's own attributes are under keys ``flaregen_*``."""
    return _load(path)[0]  # the pixels too: a frame whose data is damaged is not done


def filmic(x: np.ndarray) -> np.ndarray:
    """The filmic tone curve (Narkowicz's fit of the ACES reference rendering transform):
    a toe that keeps faint light dark and a shoulder that rolls highlights off to white."""
    return np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)


TONE_ROWS = 64  # rows tone-mapped at a time: buffers that stay in cache, none page-faulted


def tone_map(image: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """8-bit sRGB preview: ``image * exposure`` (default: the 99.9th percentile of non-zero
    luminance maps to 1), the :func:`filmic` curve, sRGB encoding. Zero stays black.

    The float32 operations of :func:`filmic` and of the sRGB formula, done in place on
    :data:`TONE_ROWS` rows at a time (a third of the time of a temporary image per
    operation; the same pixels)."""
    img = np.asarray(image, dtype=np.float32)
    if exposure is None:
        lum = np.maximum(img, 0.0).mean(axis=-1)
        nonzero = lum[lum > 0]
        exposure = 1.0 / float(np.percentile(nonzero, 99.9)) if nonzero.size else 1.0
    out = np.empty(img.shape, dtype=np.uint8)
    rows = img.reshape(img.shape[0], -1) if img.ndim > 1 else img.reshape(1, -1)
    flat = out.reshape(rows.shape)
    scratch = np.empty((3, min(TONE_ROWS, rows.shape[0]), rows.shape[1]), np.float32)
    for start in range(0, rows.shape[0], TONE_ROWS):
        block = rows[start:start + TONE_ROWS]
        x, den, num = scratch[:, :block.shape[0]]
        _tone_block(block, np.float32(exposure), x, den, num)
        flat[start:start + TONE_ROWS] = num
    return out


def _tone_block(block, exposure, x, den, num) -> None:
    """:func:`tone_map` of one block into ``num`` (``x``, ``den``: scratch of its shape)."""
    np.maximum(block, np.float32(0.0), out=x)
    x *= exposure
    np.multiply(x, np.float32(2.43), out=den)  # filmic: x (2.51 x + 0.03) / (x (2.43 x
    den += np.float32(0.59)                    # + 0.59) + 0.14), clipped to [0, 1]
    den *= x
    den += np.float32(0.14)
    np.multiply(x, np.float32(2.51), out=num)
    num += np.float32(0.03)
    num *= x
    num /= den
    np.clip(num, 0.0, 1.0, out=num)
    linear = num <= np.float32(0.0031308)  # sRGB: 12.92 x there, 1.055 x^(1/2.4) - 0.055 above
    np.multiply(num, np.float32(12.92), out=den)
    np.power(num, np.float32(1 / 2.4), out=num)
    num *= np.float32(1.055)
    num -= np.float32(0.055)
    np.copyto(num, den, where=linear)
    num *= np.float32(255.0)
    np.rint(num, out=num)
    np.clip(num, 0, 255, out=num)


def encode_png(rgb8: np.ndarray, level: int = 6) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes (zlib ``level`` 0..9)."""
    arr = np.ascontiguousarray(rgb8, dtype=np.uint8)
    h, w, _ = arr.shape
    raw = np.zeros((h, 1 + 3 * w), dtype=np.uint8)  # filter byte 0 (none), then the row
    raw[:, 1:] = arr.reshape(h, 3 * w)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, level)) + chunk(b"IEND", b""))


def write_png(path: str | Path, rgb8: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG (atomically: beside it, then renamed)."""
    png = encode_png(rgb8)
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
