"""A PNG decoder for iris textures: bytes in, samples in [0, 1] out.

Takes the bytes of a PNG file (the PNG specification, W3C Recommendation 2003, sections 5-11)
and the largest accepted width and height; returns a float32 (H, W, C) array: C = 1 grey,
2 grey + alpha, 3 RGB, 4 RGBA (palette images expand to RGB, or RGBA with a ``tRNS`` chunk).
Every colour type and bit depth of the specification is read (grey 1/2/4/8/16 bits, palette
1/2/4/8, the others 8/16), not interlaced. Every chunk's CRC is checked; the image data is
inflated incrementally and never beyond the size the header implies, so a small file cannot
claim much memory; the five row filters are undone with numpy (Avg and Paeth along the image's
anti-diagonals, whose pixels do not depend on each other). Anything else raises
:class:`~flaregen.errors.ImageError` naming the file.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from ..errors import ImageError

__all__ = ["PNG_MAGIC", "decode_png"]

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_SAMPLES = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}  # colour type -> samples per pixel
_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
_MAX_CHUNK = 2**31 - 1


def _chunks(data: bytes, name):
    """(type, body) of every chunk up to IEND, each CRC checked."""
    pos = len(PNG_MAGIC)
    while pos + 12 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if length > _MAX_CHUNK or not kind.isalpha():
            raise ImageError(f"{name}: damaged PNG chunk header at byte {pos}")
        end = pos + 8 + length
        if end + 4 > len(data):
            raise ImageError(f"{name}: truncated PNG chunk {kind.decode('ascii')}")
        body = data[pos + 8:end]
        (crc,) = struct.unpack(">I", data[end:end + 4])
        if zlib.crc32(kind + body) & 0xFFFFFFFF != crc:
            raise ImageError(f"{name}: PNG chunk {kind.decode('ascii')} at byte {pos} fails "
                             "its CRC check (damaged file)")
        yield kind, body
        if kind == b"IEND":
            return
        pos = end + 4
    raise ImageError(f"{name}: PNG ends without an IEND chunk (truncated file)")


def _header(body: bytes, name, max_size: int) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) of an IHDR body, checked."""
    if len(body) != 13:
        raise ImageError(f"{name}: PNG IHDR chunk has {len(body)} bytes, expected 13")
    width, height, depth, colour, method, filters, interlace = struct.unpack(">IIBBBBB", body)
    if colour not in _DEPTHS or depth not in _DEPTHS[colour]:
        raise ImageError(f"{name}: PNG colour type {colour} with bit depth {depth} is not a "
                         "valid PNG combination")
    if method != 0 or filters != 0:
        raise ImageError(f"{name}: PNG compression method {method} / filter method {filters}; "
                         "accepted: 0 / 0")
    if interlace != 0:
        raise ImageError(f"{name}: interlaced PNG (Adam7) is not supported; save it "
                         "without interlacing")
    if not (2 <= width <= max_size and 2 <= height <= max_size):
        raise ImageError(f"{name}: a {width}x{height} texture; accepted 2..{max_size} pixels "
                         "each way")
    return width, height, depth, colour


def _inflate(idat: bytes, expected: int, name) -> bytes:
    """The zlib stream inflated to exactly ``expected`` bytes (never more is held)."""
    stream = zlib.decompressobj()
    try:
        raw = stream.decompress(idat, expected + 1)
    except zlib.error as exc:
        raise ImageError(f"{name}: damaged PNG image data ({exc})") from None
    if len(raw) != expected:
        more = "more" if len(raw) > expected else f"only {len(raw)}"
        raise ImageError(f"{name}: PNG image data inflates to {more} bytes; the header implies "
                         f"{expected}")
    return raw


def _unfilter(raw: bytes, height: int, stride: int, bpp: int, name) -> np.ndarray:
    """The (height, stride) scanline bytes with the row filters undone.

    Pixel (y, p) (``bpp`` bytes) depends on (y, p - 1), (y - 1, p) and (y - 1, p - 1) only,
    so all pixels of one anti-diagonal y + p = k are reconstructed together."""
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride + 1)
    kinds = rows[:, 0]
    if kinds.max() > 4:
        y = int(np.argmax(kinds > 4))
        raise ImageError(f"{name}: PNG row {y} has unknown filter type {kinds[y]}")
    width = stride // bpp
    lines = rows[:, 1:].reshape(height, width, bpp)
    n_diag = height + width - 1
    # skewed[k, y] = lines[y, k - y]; out[k, y + 1] the reconstructed pixel (row 0 = above)
    skewed = np.zeros((height, n_diag, bpp), np.uint8)
    for y in range(height):
        skewed[y, y:y + width] = lines[y]
    skewed = np.ascontiguousarray(skewed.transpose(1, 0, 2))
    out = np.zeros((n_diag + 1, height + 1, bpp), np.uint8)  # out[-1] stays zero (k = -1)
    masks = [(kinds == t)[:, None] for t in range(5)]
    for k in range(n_diag):
        lo, hi = max(0, k - width + 1), min(height - 1, k) + 1
        a = out[k - 1, lo + 1:hi + 1].astype(np.int16)
        b = out[k - 1, lo:hi].astype(np.int16)
        c = out[k - 2, lo:hi].astype(np.int16)
        pa, pb, pc = np.abs(b - c), np.abs(a - c), np.abs(a + b - 2 * c)
        pred = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        pred = np.where(masks[3][lo:hi], (a + b) >> 1, pred)
        pred = np.where(masks[2][lo:hi], b, pred)
        pred = np.where(masks[1][lo:hi], a, pred)
        pred = np.where(masks[0][lo:hi], 0, pred)
        out[k, lo + 1:hi + 1] = skewed[k, lo:hi] + pred.astype(np.uint8)
    diagonals = out[:n_diag, 1:].transpose(1, 0, 2)  # [y, k]
    rebuilt = np.empty((height, width, bpp), np.uint8)
    for y in range(height):
        rebuilt[y] = diagonals[y, y:y + width]
    return rebuilt.reshape(height, stride)


def _samples(rows: np.ndarray, width: int, depth: int, count: int) -> np.ndarray:
    """(H, W * count) integer samples from unfiltered rows of ``depth``-bit samples."""
    if depth == 16:
        return rows.view(">u2").astype(np.uint16)
    if depth == 8:
        return rows
    per_byte = 8 // depth
    shifts = np.arange(8 - depth, -1, -depth, dtype=np.uint8)
    unpacked = (rows[:, :, None] >> shifts) & ((1 << depth) - 1)
    return unpacked.reshape(rows.shape[0], rows.shape[1] * per_byte)[:, :width * count]


def _palette(plte: bytes | None, trns: bytes | None, name) -> np.ndarray:
    """The (N, 3 or 4) palette in [0, 1] (alpha from tRNS, 1 where it gives none)."""
    if plte is None or not 3 <= len(plte) <= 768 or len(plte) % 3:
        raise ImageError(f"{name}: palette PNG needs a PLTE chunk of 1..256 RGB entries")
    colours = np.frombuffer(plte, np.uint8).reshape(-1, 3).astype(np.float32) / 255.0
    if trns is None:
        return colours
    if len(trns) > len(colours):
        raise ImageError(f"{name}: PNG tRNS chunk has {len(trns)} entries for a palette of "
                         f"{len(colours)}")
    alpha = np.ones((len(colours), 1), np.float32)
    alpha[:len(trns), 0] = np.frombuffer(trns, np.uint8) / 255.0
    return np.concatenate([colours, alpha], axis=1)


def decode_png(data: bytes, name, max_size: int) -> np.ndarray:
    """The PNG's samples as float32 (H, W, C) in [0, 1] (see the module docstring)."""
    if not data.startswith(PNG_MAGIC):
        raise ImageError(f"{name}: not a PNG file")
    header, idat, plte, trns = None, [], None, None
    for kind, body in _chunks(data, name):
        if header is None and kind != b"IHDR":
            raise ImageError(f"{name}: PNG does not start with an IHDR chunk")
        if kind == b"IHDR":
            if header is not None:
                raise ImageError(f"{name}: PNG has more than one IHDR chunk")
            header = _header(body, name, max_size)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"PLTE":
            plte = body
        elif kind == b"tRNS":
            trns = body
        elif kind[0:1].isupper() and kind != b"IEND":
            raise ImageError(f"{name}: PNG has an unknown critical chunk "
                             f"{kind.decode('ascii')}")
    if header is None:
        raise ImageError(f"{name}: PNG has no IHDR header")
    width, height, depth, colour = header
    count = _SAMPLES[colour]
    stride = (width * count * depth + 7) // 8
    raw = _inflate(b"".join(idat), height * (stride + 1), name)
    rows = _unfilter(raw, height, stride, max(1, count * depth // 8), name)
    samples = _samples(rows, width, depth, count).reshape(height, width, count)
    if colour == 3:
        palette = _palette(plte, trns if trns else None, name)
        index = samples[..., 0]
        if int(index.max()) >= len(palette):
            raise ImageError(f"{name}: PNG pixel uses palette entry {int(index.max())} of "
                             f"{len(palette)}")
        return palette[index]
    return samples.astype(np.float32) / np.float32((1 << depth) - 1)
