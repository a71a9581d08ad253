"""Decode any image a user's files hold into the one layout every reader returns: RGB uint8
``H x W x 3``.

One decoder for KITTI ``image_2`` frames and Udacity camera frames, so both agree on what
counts as a good image and on how unusual pixel formats become 8-bit RGB. PIL is imported
inside the function: the evaluator imports ``formats`` and should not pay for an imaging
library it never uses.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO

import numpy as np

from roadsight.core.errors import FormatError

# PIL's modes for 16-bit grey (PNG bit depth 16, 16-bit TIFF). ``convert("RGB")`` clips them
# at 255 instead of scaling, which turns a full-range image almost all white.
_SIXTEEN_BIT_GREY = ("I;16", "I;16L", "I;16B", "I;16N")
# Pixels whose range PIL does not know (32-bit integers, floats): no scaling to 8 bits is
# right for all of them, so they are refused rather than guessed.
_UNSCALED = ("I", "F")


def decode_rgb(source: str | Path | IO[bytes], where: str | Path) -> np.ndarray:
    """Decode ``source`` (a path or an open binary stream) fully into RGB uint8 ``H x W x 3``.

    Grey, palette and RGBA images become RGB (alpha dropped); 16-bit grey is scaled to 8 bits
    (``>> 8``, the exact inverse of writing 8-bit values as 16-bit). Anything PIL cannot
    decode — missing, empty, truncated, corrupt, a decompression bomb — is a FormatError
    naming ``where``.
    """
    from PIL import Image

    try:
        with Image.open(source) as image:
            image.load()
            pixels = _to_rgb(image, where)
    except FormatError:
        raise
    except FileNotFoundError:
        raise FormatError(where, None, "no such file") from None
    except Exception as err:
        # PIL reports broken files with many exception types (OSError, SyntaxError,
        # ValueError, struct.error, DecompressionBombError, ...): all mean "not a good image".
        raise FormatError(where, None, f"not a readable image ({err})") from None
    if pixels.ndim != 3 or pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise FormatError(where, None, f"image has no pixels (shape {pixels.shape})")
    return pixels


def _to_rgb(image: object, where: str | Path) -> np.ndarray:
    """The loaded PIL ``image`` as RGB uint8 pixels."""
    if image.mode in _SIXTEEN_BIT_GREY:
        grey = (np.asarray(image).astype(np.uint16) >> 8).astype(np.uint8)
        return np.repeat(grey[..., None], 3, axis=2)
    if image.mode in _UNSCALED:
        raise FormatError(where, None, f"pixel mode {image.mode!r} (32-bit integer or float) "
                          "has no known range to scale to 8-bit RGB")
    rgb = image if image.mode == "RGB" else image.convert("RGB")
    return np.asarray(rgb, dtype=np.uint8)


__all__ = ["decode_rgb"]
