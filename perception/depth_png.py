"""Depth images as depth cameras save them: 16-bit greyscale PNG, decoded fast.

A 640×480 depth PNG is ≈ 0.6 MB of filtered rows behind one zlib stream; decoding it is
inflating that stream and undoing each row's filter (PNG §9: None, Sub, Up, Average, Paeth on
bytes, two bytes a pixel), then the pixels' big-endian bytes to numbers. libdeflate inflates
2–3× faster than the zlib inside libpng/OpenCV, and the row filters are one compiled loop,
so a depth frame decodes in 0.4–0.5 of ``cv2.imread``'s time (``benchmarks/extraction.py``),
to the same values (tested against OpenCV on every filter type). Both release the GIL: the
recording's reading threads decode side by side.

Any other PNG (colour, palette, 8-bit, interlaced) is left to OpenCV; a file that is not a
PNG or is damaged (a chunk's CRC, the stream's checksum or length, an unknown filter) or
claims more than :data:`MAX_PIXELS` is a :class:`~perception.errors.PerceptionError` naming
it.
"""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import deflate
import numpy as np
from numba import njit

from perception.errors import PerceptionError

SIGNATURE = b"\x89PNG\r\n\x1a\n"
GREY16 = (16, 0, 0, 0, 0)  # IHDR's bit depth, colour type, compression, filter, interlace
#: The largest image read: 8192 × 8192 (depth cameras give at most ≈ 1 Mpx; a damaged or
#: hostile header's size is refused before anything that large is allocated).
MAX_PIXELS = 1 << 26


def read_depth_png(path: Path) -> np.ndarray:
    """The 16-bit single-channel image of the PNG at ``path`` (H, W) uint16, as OpenCV's
    ``IMREAD_UNCHANGED`` reads it; a PNG of any other kind as OpenCV reads it."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PerceptionError(f"{path}: missing frame") from None
    except OSError as exc:
        raise PerceptionError(f"{path}: not readable ({exc.strerror})") from None
    return decode_depth_png(data, path)


def decode_depth_png(data: bytes, name: object) -> np.ndarray:
    """:func:`read_depth_png` of a PNG file's bytes; ``name`` names it in errors."""
    if not data.startswith(SIGNATURE):
        raise PerceptionError(f"{name}: not a readable PNG (no PNG signature)")
    header, stream, transparency = _chunks(data, name)
    width, height = struct.unpack_from(">II", header)
    if width * height > MAX_PIXELS:
        raise PerceptionError(f"{name}: a {width}×{height} image, more than stiffcast reads")
    if tuple(header[8:13]) != GREY16 or transparency or width == 0 or height == 0:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise PerceptionError(f"{name}: not a readable PNG")
        return image
    stride = 2 * width + 1  # the filter-type byte, then two bytes a pixel
    try:
        rows = deflate.zlib_decompress(stream, height * stride)
    except deflate.DeflateError:
        rows = b""
    if len(rows) != height * stride:
        raise PerceptionError(f"{name}: not a readable PNG (damaged image data)")
    image = np.empty((height, width), dtype=np.uint16)
    if not _unfilter_grey16(np.frombuffer(rows, np.uint8), image):
        raise PerceptionError(f"{name}: not a readable PNG (unknown row filter)")
    return image


def _chunks(data: bytes, name: object) -> tuple[memoryview, memoryview | bytes, bool]:
    """(IHDR's 13 bytes, the IDAT chunks' bytes, whether it has a tRNS chunk — transparency,
    left to OpenCV) of a PNG, every chunk's CRC checked; views into ``data``, joined only
    when the image data spans several chunks."""
    view, header, idat, pos, transparency = memoryview(data), None, [], len(SIGNATURE), False
    while True:
        if pos + 12 > len(data):
            raise PerceptionError(f"{name}: not a readable PNG (truncated)")
        length, kind = struct.unpack_from(">I4s", data, pos)
        end = pos + 8 + length
        if end + 4 > len(data):
            raise PerceptionError(f"{name}: not a readable PNG (truncated)")
        if deflate.crc32(view[pos + 4 : end]) != struct.unpack_from(">I", data, end)[0]:
            raise PerceptionError(f"{name}: not a readable PNG (a damaged {kind!r} chunk)")
        if header is None:
            if kind != b"IHDR" or length != 13:
                raise PerceptionError(f"{name}: not a readable PNG (no IHDR first)")
            header = view[pos + 8 : end]
        elif kind == b"IDAT":
            idat.append(view[pos + 8 : end])
        elif kind == b"tRNS":
            transparency = True
        elif kind == b"IEND":
            return header, idat[0] if len(idat) == 1 else b"".join(idat), transparency
        pos = end + 4


@njit(cache=True, nogil=True)
def _unfilter_grey16(rows: np.ndarray, image: np.ndarray) -> bool:
    """Undo PNG's per-row filters on ``rows`` (H × (1 + 2W) bytes: each row's filter type,
    then its filtered bytes) into ``image`` (H, W) uint16 from big-endian pairs; False on an
    unknown filter type. Filters predict byte x from a = the byte 2 before (the same byte of
    the pixel to the left), b = the byte above, c = above-left: Sub x+a, Up x+b, Average
    x+⌊(a+b)/2⌋, Paeth x+(whichever of a, b, c is nearest a+b−c), all mod 256 (the uint8
    stores wrap)."""
    height, width = image.shape
    n = 2 * width
    prior = np.zeros(n + 2, dtype=np.uint8)  # the row above, unfiltered, after 2 zero bytes
    line = np.zeros(n + 2, dtype=np.uint8)  # the row, after the same 2 bytes (a, c = 0 there)
    for y in range(height):
        start = y * (n + 1) + 1
        kind = rows[start - 1]
        x = rows[start : start + n]
        if kind == 0:
            line[2:] = x
        elif kind == 1:
            for i in range(n):
                line[i + 2] = x[i] + line[i]
        elif kind == 2:
            for i in range(n):
                line[i + 2] = x[i] + prior[i + 2]
        elif kind == 3:
            for i in range(n):
                line[i + 2] = x[i] + ((np.int32(line[i]) + prior[i + 2]) >> 1)
        elif kind == 4:
            for i in range(n):
                a, b, c = np.int32(line[i]), np.int32(prior[i + 2]), np.int32(prior[i])
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                if pa <= pb and pa <= pc:
                    line[i + 2] = x[i] + a
                elif pb <= pc:
                    line[i + 2] = x[i] + b
                else:
                    line[i + 2] = x[i] + c
        else:
            return False
        for i in range(width):
            image[y, i] = (np.uint16(line[2 * i + 2]) << 8) | line[2 * i + 3]
        prior, line = line, prior
    return True
