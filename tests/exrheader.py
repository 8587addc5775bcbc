"""An EXR header read from the file's bytes, by the OpenEXR file layout, without the binding.

Layout (single-part scanline file): magic 76 2f 31 01, a 4-byte version, then attributes,
each ``name\\0 type\\0 size(int32 LE) value``, ended by a zero byte. A ``chlist`` holds
channels, each ``name\\0 pixel_type(int32) pLinear(uint8) 3 reserved bytes xSampling(int32)
ySampling(int32)``, ended by a zero byte. Pixel types: 0 uint, 1 half, 2 float.
"""

from __future__ import annotations

import struct
from pathlib import Path

PIXEL_TYPES = {0: "uint", 1: "half", 2: "float"}
COMPRESSION = {0: "none", 1: "rle", 2: "zips", 3: "zip", 4: "piz", 5: "pxr24", 6: "b44",
               7: "b44a", 8: "dwaa", 9: "dwab"}


def _cstring(data: bytes, at: int) -> tuple[str, int]:
    end = data.index(b"\0", at)
    return data[at:end].decode("latin-1"), end + 1


def _channels(value: bytes) -> dict[str, str]:
    out, at = {}, 0
    while value[at] != 0:
        name, at = _cstring(value, at)
        (kind,) = struct.unpack_from("<i", value, at)
        out[name] = PIXEL_TYPES[kind]
        at += 16
    return out


def _value(kind: str, value: bytes):
    if kind == "chlist":
        return _channels(value)
    if kind == "compression":
        return COMPRESSION[value[0]]
    if kind == "chromaticities":
        return struct.unpack("<8f", value)
    if kind == "float":
        return struct.unpack("<f", value)[0]
    if kind == "double":
        return struct.unpack("<d", value)[0]
    if kind == "int":
        return struct.unpack("<i", value)[0]
    if kind == "string":
        return value.decode("utf-8")
    return value


def raw_header(path: str | Path) -> dict:
    """``{attribute name: (type name, value)}`` of the EXR at ``path``."""
    data = Path(path).read_bytes()
    assert data[:4] == b"\x76\x2f\x31\x01", "not an OpenEXR file"
    out, at = {}, 8
    while data[at] != 0:
        name, at = _cstring(data, at)
        kind, at = _cstring(data, at)
        (size,) = struct.unpack_from("<i", data, at)
        at += 4
        out[name] = (kind, _value(kind, data[at:at + size]))
        at += size
    return out
