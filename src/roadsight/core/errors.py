"""Error types that the CLI turns into one line on stderr and exit code 2.

Anything that is *not* a ``RoadsightError`` is a bug and keeps its traceback, so raise these
only for problems a user can fix (bad files, bad options, missing weights).
"""

from __future__ import annotations

from pathlib import Path


class RoadsightError(Exception):
    """A problem with the user's input or environment, explained in one line."""


class FormatError(RoadsightError):
    """A file that does not follow its format; the message starts with ``path:line:``."""

    def __init__(self, path: str | Path, line: int | None, why: str) -> None:
        self.path = str(path)
        self.line = line
        self.why = why
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {why}")


class ConfigError(RoadsightError):
    """A config file or override that names an unknown key or has a wrong type."""


class CheckpointError(RoadsightError):
    """A checkpoint that is truncated, unsafe, or belongs to another task."""


class TrainingDiverged(RoadsightError):
    """The loss became NaN or infinite; the last good checkpoint is kept."""
