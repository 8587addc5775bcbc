"""EXR files that the OpenEXR binding cannot read, as the fuzzer found them: every one is an
ImageError naming the file in one line, with the library's own message in it and nothing
printed besides; a data window too large is refused before any pixel is read."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from flaregen.cli import main
from flaregen.errors import ImageError
from flaregen.render.images import read_exr, read_exr_header, write_exr
from flaregen.render.texture import read_texture


@pytest.fixture()
def good(tmp_path):
    path = tmp_path / "good.exr"
    write_exr(path, np.linspace(0, 1, 8 * 8 * 3, dtype=np.float32).reshape(8, 8, 3),
              metadata={"note": "x"})
    return path.read_bytes()


def _data_window(data: bytes, x1: int, y1: int) -> bytes:
    at = data.index(b"dataWindow\x00box2i\x00") + len(b"dataWindow\x00box2i\x00") + 4
    return data[:at] + struct.pack("<4i", 0, 0, x1, y1) + data[at + 16:]


def _bad_name(data: bytes, name: bytes) -> bytes:
    at = data.index(name)
    return data[:at] + b"\xc3" + data[at + 1:]  # not UTF-8


CASES = [
    (lambda d: _data_window(d, 7, 100_000), "not a readable OpenEXR image: .*too big"),
    (lambda d: _bad_name(d, b"compression"), "not a readable OpenEXR image"),
    (lambda d: _bad_name(d, b"flaregen_note"), "not a readable OpenEXR image"),
    (lambda d: _data_window(d, 99_999, 99_999), "a 100000x100000 EXR image"),
    (lambda d: d[:len(d) // 2], "not a readable OpenEXR image"),
]


@pytest.mark.parametrize(("make", "message"), CASES, ids=range(len(CASES)))
@pytest.mark.parametrize("reader", [read_exr, read_exr_header])
def test_malformed_exr_is_one_image_error(good, tmp_path, capfd, make, message, reader):
    path = tmp_path / "bad.exr"
    path.write_bytes(make(good))
    with pytest.raises(ImageError, match=message) as info:
        reader(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_texture_size_is_checked_before_the_pixels(good, tmp_path):
    path = tmp_path / "wide.exr"
    path.write_bytes(_data_window(good, 4095, 7))
    with pytest.raises(ImageError, match="4096x8 EXR image; accepted up to 2048 pixels each"):
        read_texture(path)


def test_cli_source_that_is_malformed_is_one_line(good, tmp_path, capsys):
    path = tmp_path / "src.exr"
    path.write_bytes(_bad_name(good, b"lineOrder"))
    code = main(["render", "--lens", "doublet", "--source", str(path), "--quiet",
                 "--out", str(tmp_path / "o.exr")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("flaregen: error: ")
    assert "src.exr" in err[0] and not (tmp_path / "o.exr").exists()
