"""Reading a small text file of a format, with every failure as a ``FormatError``."""

from __future__ import annotations

from pathlib import Path

from roadsight.core.errors import FormatError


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
