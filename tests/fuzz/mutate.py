"""Seeded mutations of bytes, text and PNG chunks (no randomness outside the given Random)."""

from __future__ import annotations

import random
import re
import struct
import zlib

NUMBERS = ["0", "-0", "1", "-1", "2", "3.5", "1e300", "-1e300", "1e-300", "nan", "inf",
           "-inf", "1e999", "9" * 40, "-" + "9" * 25, "0.0001", "4096", "65536", "1_0",
           "2147483648", "-2147483649", "18446744073709551616", "9" * 5000]
WORDS = ['"x"', '""', "true", "[]", "{}", "[1]", '"N-BK7"', '"air"', '"iris"', "null",
         "INFINITY", "STOP", "MIRROR", '"\\u0000"', '"é"', "1979-05-27"]
_NUMBER = re.compile(rb"(?<![\w.])[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
_TOKEN = re.compile(rb'"[^"\n]*"|[A-Za-z_][\w-]*')


def replace_match(rng: random.Random, data: bytes, pattern: re.Pattern,
                  values: list[str]) -> bytes:
    """``data`` with one match of ``pattern`` replaced by one of ``values``."""
    matches = list(pattern.finditer(data))
    if not matches:
        return data
    m = rng.choice(matches)
    return data[:m.start()] + rng.choice(values).encode() + data[m.end():]


def line_op(rng: random.Random, data: bytes) -> bytes:
    """Delete, repeat or swap lines."""
    lines = data.split(b"\n")
    i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
    op = rng.randrange(3)
    if op == 0:
        del lines[i]
    elif op == 1:
        lines.insert(i, lines[j])
    else:
        lines[i], lines[j] = lines[j], lines[i]
    return b"\n".join(lines)


def _nest(rng: random.Random, data: bytes) -> bytes:
    depth = rng.choice([50, 1000, 5000, 100_000])
    opener, closer = rng.choice([(b"[", b"]"), (b"{\"a\": ", b"}"), (b"(", b")")])
    return replace_match(rng, data, _NUMBER, [(opener * depth + b"1" + closer * depth).decode()])


def mutate_bytes(rng: random.Random, data: bytes) -> bytes:
    """One byte-level mutation: flips, inserted random bytes, a cut, a repeated range."""
    if not data:
        return rng.randbytes(rng.randrange(1, 16))
    kind = rng.randrange(5)
    at = rng.randrange(len(data))
    if kind == 0:
        out = bytearray(data)
        for _ in range(rng.randrange(1, 6)):
            out[rng.randrange(len(out))] = rng.randrange(256)
        return bytes(out)
    if kind == 1:
        return data[:at] + rng.randbytes(rng.randrange(1, 9)) + data[at:]
    if kind == 2:
        return data[:at]
    if kind == 3:
        end = min(len(data), at + rng.randrange(1, 64))
        return data[:end] + data[at:end] * rng.randrange(1, 4) + data[end:]
    return data[:at] + data[at + rng.randrange(1, 32):]


def mutate_text(rng: random.Random, data: bytes) -> bytes:
    """One text-level mutation (lines, numbers, words, nesting, encodings) or a byte one."""
    kind = rng.randrange(9)
    if kind == 0:
        return line_op(rng, data)
    if kind in (1, 2):
        return replace_match(rng, data, _NUMBER, NUMBERS)
    if kind == 3:
        return replace_match(rng, data, _TOKEN, WORDS + NUMBERS[:6])
    if kind == 4:
        return _nest(rng, data)
    if kind == 5:
        return rng.choice([b"\xef\xbb\xbf", b"\xff\xfe", b"\x00", b""]) + data
    if kind == 6:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            return mutate_bytes(rng, data)
        return text.encode(rng.choice(["utf-16", "utf-16-le", "latin-1", "utf-8"]),
                           "replace")[:None if rng.random() < 0.7 else -1]
    return mutate_bytes(rng, data)


def _chunks(png: bytes) -> list[list]:
    out, pos = [], 8
    while pos + 12 <= len(png):
        length, kind = struct.unpack(">I4s", png[pos:pos + 8])
        out.append([kind, png[pos + 8:pos + 8 + length]])
        pos += 12 + length
    return out


def _pack(chunks: list[list], crc_ok: bool) -> bytes:
    body = b""
    for kind, data in chunks:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        if not crc_ok:
            crc ^= 1
        body += struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)
    return b"\x89PNG\r\n\x1a\n" + body


def _ihdr(rng: random.Random, body: bytes) -> bytes:
    fields = list(struct.unpack(">IIBBBBB", body)) if len(body) == 13 else [4, 4, 8, 0, 0, 0, 0]
    i = rng.randrange(7)
    fields[i] = rng.choice([0, 1, 2, 3, 4, 6, 8, 16, 2048, 2049, 2**31 - 1] if i < 2
                           else [0, 1, 2, 3, 4, 5, 6, 7, 8, 16, 255])
    return struct.pack(">IIBBBBB", *fields)


def _idat(rng: random.Random, data: bytes) -> bytes:
    try:
        raw = bytearray(zlib.decompress(data))
    except zlib.error:
        return mutate_bytes(rng, data)
    op = rng.randrange(4)
    if op == 0 and raw:
        raw[rng.randrange(len(raw))] = rng.randrange(256)  # a filter byte or a sample
    elif op == 1:
        raw = raw[:rng.randrange(len(raw) + 1)]
    elif op == 2:
        raw += bytes(rng.choice([1, 1000, 1 << 20, 64 << 20]))  # up to a 64 MiB bomb
    else:
        raw = bytearray(rng.randbytes(len(raw)))
    return zlib.compress(bytes(raw), 9)


def mutate_png(rng: random.Random, png: bytes) -> bytes:
    """A chunk-aware mutation (IHDR fields, IDAT contents, PLTE/tRNS, chunk order), CRCs
    recomputed most of the time so that the decoder itself is reached; or a byte one."""
    chunks = _chunks(png)
    if not chunks or rng.random() < 0.25:
        return mutate_bytes(rng, png)
    kind = rng.randrange(6)
    if kind == 0:
        for chunk in chunks:
            if chunk[0] == b"IHDR":
                chunk[1] = _ihdr(rng, chunk[1])
    elif kind == 1:
        for chunk in chunks:
            if chunk[0] == b"IDAT":
                chunk[1] = _idat(rng, chunk[1])
    elif kind == 2:
        chunks.insert(rng.randrange(len(chunks) + 1),
                      [rng.choice([b"PLTE", b"tRNS", b"IHDR", b"IDAT", b"tEXt", b"ABCD"]),
                       rng.randbytes(rng.choice([0, 1, 3, 12, 13, 300, 769]))])
    elif kind == 3 and len(chunks) > 1:
        i, j = rng.randrange(len(chunks)), rng.randrange(len(chunks))
        chunks[i], chunks[j] = chunks[j], chunks[i]
    elif kind == 4:
        del chunks[rng.randrange(len(chunks))]
    else:
        chunk = rng.choice(chunks)
        chunk[1] = mutate_bytes(rng, chunk[1])
    return _pack(chunks, crc_ok=rng.random() < 0.85)


def mutants(rng: random.Random, seed: bytes, mutate, most: int = 3) -> bytes:
    """``seed`` after 1..``most`` mutations."""
    data = seed
    for _ in range(rng.randint(1, most)):
        data = mutate(rng, data)
    return data
