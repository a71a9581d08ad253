"""The one check of every ``--model`` / ``--detector`` option: the file is of the right task.

The option's callback queues the check and the command runs it once the whole command line is
parsed (so a typo in another option is still reported first, as a usage error), before the
command body loads data, opens a socket or writes anything (``core.checkpoint.require_task``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

_PENDING = "roadsight.model_checks"


def _run(checks: list[Callable[[], None]]) -> None:
    for check in checks:
        check()


class CheckedCommand(click.Command):
    """A command that runs its queued model checks right after parsing its arguments."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        rest = super().parse_args(ctx, args)
        if not ctx.resilient_parsing:
            _run(ctx.meta.pop(_PENDING, []))
        return rest


class CheckedGroup(click.Group):
    """A group whose commands (and subgroups) are :class:`CheckedCommand`s."""

    command_class = CheckedCommand
    group_class = type  # subgroups are CheckedGroups too


def needs_task(*tasks: str, onnx: bool = False) -> Callable[[click.Context, click.Parameter,
                                                            Any], Any]:
    """Callback refusing a model file (or each of a repeated option) not of one of ``tasks``."""

    def callback(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value is None or ctx.resilient_parsing:
            return value
        from roadsight.core.checkpoint import require_task

        paths = value if isinstance(value, tuple | list) else (value,)

        def check() -> None:
            for path in paths:
                require_task(path, tasks, onnx=onnx)

        if isinstance(ctx.command, CheckedCommand):
            ctx.meta.setdefault(_PENDING, []).append(check)
        else:
            check()  # a command outside a CheckedGroup: check at once rather than never
        return value

    return callback
