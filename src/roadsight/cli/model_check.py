"""The one check of every ``--model`` / ``--detector`` option: the file is of the right task.

Used as a click callback, so it runs while the command line is parsed, before the command
loads data, opens a socket or writes anything (``core.checkpoint.require_task``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click


def needs_task(*tasks: str, onnx: bool = False) -> Callable[[click.Context, click.Parameter,
                                                            Any], Any]:
    """Callback refusing a model file (or each of a repeated option) not of one of ``tasks``."""

    def check(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value is None or ctx.resilient_parsing:
            return value
        from roadsight.core.checkpoint import require_task

        for path in value if isinstance(value, tuple | list) else (value,):
            require_task(path, tasks, onnx=onnx)
        return value

    return check
