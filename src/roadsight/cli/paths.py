"""The click type of every option that names something a command writes.

Why: an output path of the wrong kind (``--json`` naming a folder, ``--plots`` naming a file,
``--out a.txt/sub`` under a file) used to surface as ``IsADirectoryError`` or
``FileExistsError`` from deep inside the writer, after the work was done. Checked while the
command line is parsed, it is one usage line and exit code 2 before anything runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click


class OutputPath(click.Path):
    """``click.Path`` for outputs: the kind is checked if the path exists (``file_okay`` /
    ``dir_okay`` as in click), its nearest existing ancestor must be a folder, and with
    ``suffixes`` the name must end in one of them (a PNG written under ``sheet.txt`` is a
    mistake the user would only find later)."""

    def __init__(self, *, file_okay: bool = True, dir_okay: bool = True,
                 path_type: type | None = None, suffixes: tuple[str, ...] = ()) -> None:
        super().__init__(exists=False, file_okay=file_okay, dir_okay=dir_okay,
                         path_type=path_type)
        self.suffixes = suffixes  # lower case; empty = any name

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        converted = super().convert(value, param, ctx)
        path = Path(converted)
        for parent in path.absolute().parents:
            if parent.exists():
                if not parent.is_dir():
                    self.fail(f"{str(path)!r}: {str(parent)!r} is a file, not a folder", param,
                              ctx)
                break
        if self.suffixes and path.suffix.lower() not in self.suffixes:
            self.fail(f"{str(path)!r}: the file written is {' or '.join(self.suffixes)}; give"
                      " a name ending so", param, ctx)
        return converted
