"""PNG files of rendered frames, encoded for speed: the Sub filter and a fast deflate.

A rendered frame carries sensor noise, so deflate's string matching finds little to match;
what makes its PNG small is the filter (neighbouring pixels differ by little) and the entropy
coding of what is left. Filtering every row with Sub in numpy and deflating it with ISA-L
(PyPI ``isal``, level 1) takes about a sixth of the CPU time of PIL's zlib level 1 with
libpng's adaptive filters, for files no larger; without ``isal``, zlib's Huffman-only mode
gives the same size at about half PIL's time. The file is an ordinary 8-bit RGB PNG
(lossless: it decodes to exactly the rendered pixels whichever compressor wrote it; only the
compressed bytes differ between the two).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_bytes

try:  # Intel's ISA-L deflate: the same format as zlib's, several times faster
    from isal import isal_zlib
except ImportError:  # pragma: no cover - depends on the installation
    isal_zlib = None

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_FILTER_SUB = 1  # each byte minus the same channel of the pixel to its left


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))


def encode_png(rgb: np.ndarray) -> bytes:
    """The PNG file of an ``H x W x 3`` uint8 RGB image."""
    pixels = np.asarray(rgb)
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 uint8 array, got {pixels.dtype} {pixels.shape}")
    height, width = pixels.shape[:2]
    if height == 0 or width == 0:
        raise ValueError(f"cannot encode an image without pixels ({pixels.shape})")
    rows = pixels.reshape(height, width * 3)
    scanlines = np.empty((height, width * 3 + 1), np.uint8)
    scanlines[:, 0] = _FILTER_SUB
    scanlines[:, 1:4] = rows[:, :3]
    np.subtract(rows[:, 3:], rows[:, :-3], out=scanlines[:, 4:])  # wraps mod 256, as PNG says
    if isal_zlib is not None:
        data = isal_zlib.compress(scanlines, 1)
    else:
        deflate = zlib.compressobj(1, zlib.DEFLATED, 15, 9, zlib.Z_HUFFMAN_ONLY)
        data = deflate.compress(scanlines) + deflate.flush()
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB, no interlace
    return _SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write ``rgb`` as the PNG file ``path`` (atomic: a reader never sees half a file)."""
    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"images are written as PNG; name the file .png, not {path}")
    atomic_write_bytes(path, encode_png(rgb))
