"""Reading a small text file of a format (every failure a ``FormatError``), and its numbers."""

from __future__ import annotations

import re
from pathlib import Path

from roadsight.core.errors import FormatError

# A decimal number as KITTI's files (and every tool that writes them) print it: ``12``,
# ``-3.5``, ``.5``, ``5.``, ``1e-3``. Not ``nan``, ``inf``, ``0x10`` or ``1_0``, which
# Python's float() would take.
DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def read_format_text(path: str | Path) -> str:
    """The UTF-8 text of ``path``; missing, undecodable or unreadable files are FormatErrors."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except UnicodeDecodeError:
        raise FormatError(path, None, "not UTF-8 text") from None
    except OSError as err:
        raise FormatError(path, None, f"cannot read: {err.strerror or err}") from None
