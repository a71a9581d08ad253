"""Camera images (``image_2/NNNNNN.png``) as RGB uint8 ``H x W x 3`` arrays.

PIL is imported inside the functions: the evaluator imports ``kitti_object`` and should not
pay for an imaging library it never uses.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import FormatError
from roadsight.formats.image import decode_rgb


def read_image(path: str | Path) -> np.ndarray:
    """Decode an image fully; grey, palette and RGBA images become RGB (alpha dropped), 16-bit
    grey is scaled to 8 bits (the decoder Udacity camera frames share: ``formats/image.py``).

    A missing, truncated, empty or non-image file is a FormatError.
    """
    return decode_rgb(path, path)


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` from the file header only (fast: no pixels decoded)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            width, height = image.size
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except Exception as err:
        # Same as read_image: any PIL failure means the header is unreadable.
        raise FormatError(path, None, f"not a readable image ({err})") from None
    if width <= 0 or height <= 0:
        raise FormatError(path, None, f"image has no pixels ({width}x{height})")
    return width, height


def write_image(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 ``H x W x 3`` array as PNG (the format of KITTI's image_2). Atomic."""
    from PIL import Image

    pixels = np.asarray(rgb)
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 uint8 array, got {pixels.dtype} {pixels.shape}")
    if pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise ValueError(f"cannot write an image without pixels ({pixels.shape})")
    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"images are written as PNG; name the file .png, not {path}")
    buffer = io.BytesIO()
    # Fastest zlib level: ~4x quicker than PIL's default for ~3% larger files, and PNG stays
    # lossless, so data-set generation is not bound by compression.
    Image.fromarray(np.ascontiguousarray(pixels)).save(buffer, format="PNG", compress_level=1)
    atomic_write_bytes(path, buffer.getvalue())
