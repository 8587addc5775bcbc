"""The PNG decoder against files written here from the specification: every colour type, bit
depth and row filter read back exactly; damaged, hostile and oversized files refused in one
line naming the file, with memory bounded by the size the header implies."""

from __future__ import annotations

import struct
import tracemalloc
import zlib

import numpy as np
import pytest

from flaregen.errors import ImageError
from flaregen.render.png import decode_png
from flaregen.render.texture import MAX_TEXTURE, read_texture

from .pngfile import chunk, png_bytes

COMBINATIONS = [(0, 1), (0, 2), (0, 4), (0, 8), (0, 16), (2, 8), (2, 16), (3, 1), (3, 2),
                (3, 4), (3, 8), (4, 8), (4, 16), (6, 8), (6, 16)]
CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


@pytest.mark.parametrize(("colour", "depth"), COMBINATIONS)
def test_every_colour_type_and_depth_reads_back_exactly(colour, depth):
    rng = np.random.default_rng(10 * colour + depth)
    h, w = 23, 13  # odd width: sub-byte rows end in padding bits
    top = (1 << depth) - 1
    samples = rng.integers(0, top + 1, size=(h, w, CHANNELS[colour]))
    kinds = rng.integers(0, 5, size=h).tolist()
    palette = rng.integers(0, 256, size=(top + 1, 3)) if colour == 3 else None
    got = decode_png(png_bytes(samples, colour, depth, kinds, palette=palette), "t.png", 64)
    expected = palette[samples[..., 0]] / 255.0 if colour == 3 else samples / top
    assert got.shape == expected.shape and got.dtype == np.float32
    assert np.allclose(got, expected, atol=1e-7)


def test_palette_transparency_becomes_alpha():
    palette = [[255, 0, 0], [0, 255, 0], [0, 0, 255]]
    index = np.array([[0, 1], [2, 0]])[..., None]
    got = decode_png(png_bytes(index, 3, 8, palette=palette, trns=[0, 128]), "t.png", 64)
    assert got.shape == (2, 2, 4)
    assert np.allclose(got[..., 3], [[0, 128 / 255], [1, 0]])
    assert np.allclose(got[1, 0, :3], [0, 0, 1])
    with pytest.raises(ImageError, match="palette entry 2 of 2"):
        decode_png(png_bytes(index, 3, 8, palette=palette[:2]), "t.png", 64)


def test_a_large_paeth_image_decodes_exactly():
    """What ordinary encoders write (Paeth rows) at the largest accepted size."""
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:MAX_TEXTURE, 0:MAX_TEXTURE]
    samples = np.stack([x % 256, y % 256, (x + y) % 256, rng.integers(0, 256, x.shape)],
                       -1).astype(np.uint8)
    data = png_bytes(samples, 6, 8, kinds=[4] * MAX_TEXTURE, level=1)
    got = decode_png(data, "big.png", MAX_TEXTURE)
    assert np.array_equal(np.rint(got * 255).astype(int), samples)


def _bomb(inflated: int) -> bytes:
    """A 4x4 grey PNG whose image data inflates to ``inflated`` zero bytes."""
    stream = zlib.compressobj(9)
    block = bytes(1 << 20)
    body = b"".join(stream.compress(block) for _ in range(inflated >> 20)) + stream.flush()
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 4, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", body) + chunk(b"IEND", b""))


def test_a_zlib_bomb_is_refused_without_inflating_it():
    data = _bomb(64 << 20)
    assert len(data) < 1 << 18
    tracemalloc.start()
    try:
        with pytest.raises(ImageError, match="inflates to more bytes"):
            decode_png(data, "bomb.png", 64)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


def _with_ihdr(body: bytes) -> bytes:
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", body) + chunk(b"IEND", b"")


def _flip(data: bytes, at: int) -> bytes:
    return data[:at] + bytes([data[at] ^ 0x40]) + data[at + 1:]


GOOD = png_bytes(np.arange(16).reshape(4, 4, 1), 0, 8)
BAD = [
    (_flip(GOOD, 45), "fails its CRC check"),
    (_with_ihdr(b"\x00\x00\x00\x04\x00\x00\x00\x04\x08\x00\x00\x00"), "IHDR chunk has 12 bytes"),
    (_with_ihdr(struct.pack(">IIBBBBB", 4, 4, 8, 0, 0, 0, 1)), "interlaced"),
    (_with_ihdr(struct.pack(">IIBBBBB", 4, 4, 16, 3, 0, 0, 0)), "not a valid PNG combination"),
    (_with_ihdr(struct.pack(">IIBBBBB", 1 << 20, 4, 8, 0, 0, 0, 0)), "accepted 2..64"),
    (GOOD[:60], "truncated"),
    (GOOD[:33] + chunk(b"ABCD", b"") + GOOD[33:], "unknown critical chunk ABCD"),
    (GOOD[:-12], "without an IEND"),
    (png_bytes(np.zeros((4, 4, 1)), 0, 8)[:8] + GOOD[33:], "does not start with an IHDR"),
]


@pytest.mark.parametrize(("data", "message"), BAD, ids=[m for _, m in BAD])
def test_damaged_files_are_refused_naming_the_file(data, message):
    with pytest.raises(ImageError, match=message) as info:
        decode_png(data, "bad.png", 64)
    assert str(info.value).startswith("bad.png: ") and "\n" not in str(info.value)


def test_ancillary_chunks_are_skipped_and_filters_checked():
    text = chunk(b"tEXt", b"Comment\x00hello")
    data = GOOD[:33] + text + GOOD[33:]
    assert np.allclose(decode_png(data, "t.png", 64)[..., 0], np.arange(16).reshape(4, 4) / 255)
    raw = bytearray(zlib.decompress(GOOD[41:41 + struct.unpack(">I", GOOD[33:37])[0]]))
    raw[5] = 7  # the second row's filter byte
    bad = GOOD[:33] + chunk(b"IDAT", zlib.compress(bytes(raw))) + chunk(b"IEND", b"")
    with pytest.raises(ImageError, match="row 1 has unknown filter type 7"):
        decode_png(bad, "t.png", 64)


def test_texture_of_a_palette_png_is_its_luminance(tmp_path):
    path = tmp_path / "pal.png"
    path.write_bytes(png_bytes(np.array([[0, 1], [1, 1]])[..., None], 3, 1,
                               palette=[[0, 0, 0], [255, 255, 0]]))
    assert np.allclose(read_texture(path), [[0, 2 / 3], [2 / 3, 2 / 3]])
