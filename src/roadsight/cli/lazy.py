"""A click group whose subcommands are imported only when they are used.

Why: ``roadsight eval kitti-object`` must start in well under a second, so importing the CLI
must not drag in torch (or anything heavy) for commands that do not need it. Each subcommand
is named by ``"module:attribute"``; a subcommand whose module does not exist yet belongs to a
capability that is not built, and says so in one line with exit code 2.
"""

from __future__ import annotations

import importlib
import importlib.util

import click


class NotBuiltCommand(click.Command):
    """Stands in for a capability that is not implemented yet; exits 2 when run."""

    def __init__(self, name: str, what: str) -> None:
        self.what = what
        super().__init__(
            name,
            help=f"(not built yet) {what}",
            short_help=f"(not built yet) {what}",
            context_settings={"ignore_unknown_options": True, "allow_extra_args": True},
            add_help_option=False,
        )

    def invoke(self, ctx: click.Context) -> None:
        click.echo(f"roadsight {ctx.command_path.split(' ', 1)[-1]}: not built yet ({self.what})",
                   err=True)
        ctx.exit(2)


class LazyGroup(click.Group):
    """Group with subcommands given as ``{name: ("module:attr", one-line help)}``."""

    def __init__(self, *args, lazy: dict[str, tuple[str, str]] | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.lazy = dict(lazy or {})

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.lazy})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in self.commands:
            return self.commands[cmd_name]
        if cmd_name not in self.lazy:
            return None
        target, what = self.lazy[cmd_name]
        module_name, attr = target.split(":")
        if importlib.util.find_spec(module_name) is None:
            return NotBuiltCommand(cmd_name, what)
        command = getattr(importlib.import_module(module_name), attr)
        self.commands[cmd_name] = command
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Listing must not import every subcommand (that would import torch): show the
        # registered one-line help instead, marking what is not built yet.
        rows = []
        for name in self.list_commands(ctx):
            if name in self.lazy:
                target, what = self.lazy[name]
                built = importlib.util.find_spec(target.split(":")[0]) is not None
                rows.append((name, what if built else f"(not built yet) {what}"))
            else:
                rows.append((name, self.commands[name].get_short_help_str()))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)
