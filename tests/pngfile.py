"""A PNG writer for tests, from the specification (sections 9-11): any colour type, bit depth
and per-row filter, so that the decoder is checked against files whose bytes we chose."""

from __future__ import annotations

import struct
import zlib

import numpy as np


def chunk(kind: bytes, body: bytes) -> bytes:
    """One PNG chunk: length, type, body, CRC."""
    return struct.pack(">I", len(body)) + kind + body + struct.pack(
        ">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def _paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def _pack(samples: np.ndarray, depth: int) -> np.ndarray:
    """(H, N) integer samples as (H, bytes) scanline bytes."""
    if depth == 16:
        return samples.astype(">u2").view(np.uint8).reshape(samples.shape[0], -1)
    if depth == 8:
        return samples.astype(np.uint8)
    per_byte = 8 // depth
    h, n = samples.shape
    padded = np.zeros((h, -(-n // per_byte) * per_byte), np.uint16)
    padded[:, :n] = samples
    groups = padded.reshape(h, -1, per_byte)
    shifts = np.arange(8 - depth, -1, -depth)
    return (groups << shifts).sum(axis=-1).astype(np.uint8)


def filtered_rows(scan: np.ndarray, bpp: int, kinds) -> bytes:
    """The filter byte and the filtered bytes of every row (``kinds``: one filter per row)."""
    cur = scan.astype(np.int16)
    prev = np.vstack([np.zeros((1, cur.shape[1]), np.int16), cur[:-1]])
    left = np.hstack([np.zeros((cur.shape[0], bpp), np.int16), cur[:, :-bpp]])
    upleft = np.hstack([np.zeros((cur.shape[0], bpp), np.int16), prev[:, :-bpp]])
    preds = [np.zeros_like(cur), left, prev, (left + prev) // 2, _paeth(left, prev, upleft)]
    out = bytearray()
    for y, kind in enumerate(kinds):
        out.append(kind)
        out += ((cur[y] - preds[kind][y]) & 0xFF).astype(np.uint8).tobytes()
    return bytes(out)


def png_bytes(samples: np.ndarray, colour: int, depth: int, kinds=None, palette=None,
              trns=None, level: int = 6) -> bytes:
    """A PNG of (H, W, C) integer ``samples`` (palette indices for colour type 3)."""
    h, w = samples.shape[:2]
    scan = _pack(samples.reshape(h, -1), depth)
    bpp = max(1, samples.shape[2] * depth // 8)
    kinds = [y % 5 for y in range(h)] if kinds is None else kinds
    body = [chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0))]
    if palette is not None:
        body.append(chunk(b"PLTE", np.asarray(palette, np.uint8).tobytes()))
    if trns is not None:
        body.append(chunk(b"tRNS", np.asarray(trns, np.uint8).tobytes()))
    body.append(chunk(b"IDAT", zlib.compress(filtered_rows(scan, bpp, kinds), level)))
    return b"\x89PNG\r\n\x1a\n" + b"".join(body) + chunk(b"IEND", b"")
