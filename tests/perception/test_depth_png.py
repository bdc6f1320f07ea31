"""The depth PNG decoder against OpenCV's, on every PNG row filter, and on damaged files."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from perception.depth_png import decode_depth_png, read_depth_png
from perception.errors import PerceptionError

OPENCV_FILTERS = {
    "none": cv2.IMWRITE_PNG_FILTER_NONE,
    "sub": cv2.IMWRITE_PNG_FILTER_SUB,
    "up": cv2.IMWRITE_PNG_FILTER_UP,
    "average": cv2.IMWRITE_PNG_FILTER_AVG,
    "paeth": cv2.IMWRITE_PNG_FILTER_PAETH,
    "adaptive": cv2.IMWRITE_PNG_ALL_FILTERS,
}


def depth_image(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """A depth camera's 16-bit image [mm]: a tilted plane and a ball, sensor noise, and holes
    (0) in patches and single pixels; a few readings near the top of the range (the high
    byte's carries)."""
    v, u = np.mgrid[0:height, 0:width].astype(float)
    z = 1500 + 900 * rng.uniform(-1, 1) * u / max(width, 1) + 400 * v / max(height, 1)
    ball = (u - rng.uniform(0, width)) ** 2 + (v - rng.uniform(0, height)) ** 2
    z = np.where(ball < (0.3 * min(height, width)) ** 2, z - 600 + np.sqrt(ball), z)
    z = z + rng.normal(0, 3 + 1e-6 * z**2, z.shape)
    image = np.clip(np.round(z), 1, 65535).astype(np.uint16)
    image[rng.random(image.shape) < 0.03] = 0
    image[: height // 3, : width // 4] = 0
    image[rng.random(image.shape) < 0.01] = rng.integers(60000, 65536)
    return image


def chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def encode_grey16(image: np.ndarray, filters: list[int], idat_size: int) -> bytes:
    """A PNG written here, independently of OpenCV: each row filtered with its own type
    (``filters``, PNG §9), the stream split into IDAT chunks of ``idat_size`` bytes."""
    height, width = image.shape
    data = image.astype(">u2").view(np.uint8).reshape(height, 2 * width).astype(np.int32)
    prior = np.zeros(2 * width, np.int32)
    rows = []
    for y in range(height):
        x = data[y]
        a = np.concatenate([[0, 0], x[:-2]]).astype(np.int32)[: 2 * width]
        b = prior
        c = np.concatenate([[0, 0], prior[:-2]]).astype(np.int32)[: 2 * width]
        kind = filters[y % len(filters)]
        if kind == 0:
            predicted = np.zeros_like(x)
        elif kind == 1:
            predicted = a
        elif kind == 2:
            predicted = b
        elif kind == 3:
            predicted = (a + b) // 2
        else:
            p = a + b - c
            pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
            predicted = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        rows.append(bytes([kind]) + ((x - predicted) % 256).astype(np.uint8).tobytes())
        prior = x
    stream = zlib.compress(b"".join(rows), 6)
    header = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    parts = [stream[i : i + idat_size] for i in range(0, len(stream), idat_size)] or [b""]
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + b"".join(chunk(b"IDAT", p) for p in parts)
        + chunk(b"IEND", b"")
    )


@pytest.mark.parametrize("name", sorted(OPENCV_FILTERS))
def test_decodes_what_opencv_writes_to_the_same_values(tmp_path, name):
    rng = np.random.default_rng(len(name))
    image = depth_image(rng, 97, 131)  # odd sizes: no row or pixel count a power of two
    path = tmp_path / f"{name}.png"
    cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_FILTER, OPENCV_FILTERS[name]])
    decoded = read_depth_png(path)
    assert decoded.dtype == np.uint16
    np.testing.assert_array_equal(decoded, image)
    np.testing.assert_array_equal(decoded, cv2.imread(str(path), cv2.IMREAD_UNCHANGED))


@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(1, 40),
    width=st.integers(1, 50),
    filters=st.lists(st.integers(0, 4), min_size=1, max_size=6),
    idat_size=st.integers(1, 4000),
)
def test_every_row_filter_and_chunking_decodes_as_opencv_does(
    seed, height, width, filters, idat_size
):
    image = depth_image(np.random.default_rng(seed), height, width)
    data = encode_grey16(image, filters, idat_size)
    decoded = decode_depth_png(data, "drawn.png")
    np.testing.assert_array_equal(decoded, image)
    opencv = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decoded, opencv)


@pytest.mark.parametrize(
    "image",
    [
        np.arange(12 * 10, dtype=np.uint8).reshape(12, 10),  # 8-bit grey
        np.arange(12 * 10 * 3, dtype=np.uint16).reshape(12, 10, 3),  # 16-bit colour
    ],
    ids=["8-bit", "16-bit colour"],
)
def test_other_pngs_are_read_as_opencv_reads_them(tmp_path, image):
    path = tmp_path / "other.png"
    cv2.imwrite(str(path), image)
    decoded = read_depth_png(path)
    np.testing.assert_array_equal(decoded, cv2.imread(str(path), cv2.IMREAD_UNCHANGED))


def damaged(data: bytes, what: str) -> bytes:
    """``data`` (a PNG) damaged as ``what`` says, chunk CRCs kept valid where noted."""
    body_at = 8 + 8 + 13 + 4 + 8  # the first IDAT chunk's data
    (length,) = struct.unpack(">I", data[body_at - 8 : body_at - 4])
    if what == "truncated":
        return data[: len(data) // 2]
    if what == "a flipped byte":
        return data[: body_at + 5] + bytes([data[body_at + 5] ^ 0x10]) + data[body_at + 6 :]
    stream = zlib.decompress(data[body_at : body_at + length])
    if what == "an unknown row filter":  # valid CRC and checksum, filter type 7
        stream = bytes([7]) + stream[1:]
    elif what == "rows missing":  # a valid stream, one row short
        stream = stream[: len(stream) - len(stream) // 3]
    return (
        data[: body_at - 8] + chunk(b"IDAT", zlib.compress(stream)) + data[body_at + length + 4 :]
    )


@pytest.mark.parametrize(
    "what", ["truncated", "a flipped byte", "an unknown row filter", "rows missing", "not a PNG"]
)
def test_a_damaged_file_is_an_error_naming_it(tmp_path, what):
    image = depth_image(np.random.default_rng(3), 30, 40)
    data = encode_grey16(image, [1], 1 << 20)
    path = tmp_path / "000007.png"
    path.write_bytes(b"just some text, no image" if what == "not a PNG" else damaged(data, what))
    with pytest.raises(PerceptionError, match=r"000007\.png: not a readable PNG"):
        read_depth_png(path)


def test_an_absurd_size_is_refused_before_it_is_allocated(tmp_path):
    header = struct.pack(">IIBBBBB", 1 << 20, 1 << 20, 16, 0, 0, 0, 0)  # 2^40 pixels
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0"))
    path = tmp_path / "000001.png"
    path.write_bytes(data + chunk(b"IEND", b""))
    with pytest.raises(PerceptionError, match=r"000001\.png: a 1048576×1048576 image"):
        read_depth_png(path)


def test_a_missing_frame_is_an_error_naming_it(tmp_path):
    with pytest.raises(PerceptionError, match=r"000003\.png: missing frame"):
        read_depth_png(tmp_path / "000003.png")
