"""Bad command lines: every built command explains itself with --help, and refuses unknown
options, non-numbers, impossible numbers and missing inputs with exit code 2 and one error
line — never a traceback, and without creating the outputs it was asked for.

Commands are discovered from ``roadsight.cli.main.main_group`` when the tests are collected,
so a command that is built tomorrow is covered without editing this file; commands still
marked "not built yet" are left out.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click
import pytest

from roadsight.cli.lazy import NotBuiltCommand
from roadsight.cli.main import main_group
from roadsight.cli.paths import OutputPath

Cli = Callable[..., tuple[int, str, str]]  # the ``cli`` fixture of conftest.py

# Parameters that name something a command writes; every other path parameter is an input.
OUTPUT_PARAMS = {"out", "out_dir", "run_dir", "json_out", "json_path", "plots_dir", "plot",
                 "save", "record", "video"}
# Integer options that count things (must be positive) and float options that are shares.
COUNT_PARAMS = {"frames", "n_frames", "sequences", "repeats", "workers", "objects", "steps",
                "k", "batch_size", "calib_frames", "threads", "width", "height", "max_frames",
                "max_steps", "max_messages"}
SHARE_PARAMS = {"val_fraction", "val", "test", "drop", "false_positives", "last", "recovery"}


def _built_commands() -> list[tuple[tuple[str, ...], click.Command]]:
    found = []

    def walk(group: click.Group, path: tuple[str, ...], ctx: click.Context) -> None:
        for name in group.list_commands(ctx):
            command = group.get_command(ctx, name)
            if command is None or isinstance(command, NotBuiltCommand):
                continue
            found.append(((*path, name), command))
            if isinstance(command, click.Group):
                walk(command, (*path, name), click.Context(command, parent=ctx, info_name=name))

    walk(main_group, (), click.Context(main_group, info_name="roadsight"))
    return found


COMMANDS = _built_commands()
LEAVES = [(path, command) for path, command in COMMANDS if not isinstance(command, click.Group)]


def _ids(items: list[tuple[tuple[str, ...], click.Command]]) -> list[str]:
    return [" ".join(path) for path, _ in items]


def _error_line(err: str) -> str:
    """The one error line on stderr (click adds its usage lines around usage errors)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.lower().startswith("error")]
    assert len(lines) == 1, f"expected one error line, got {err!r}"
    return lines[0]


def _path_params(command: click.Command) -> tuple[list[click.Parameter], list[click.Parameter]]:
    """(inputs, outputs) among the command's path parameters."""
    paths = [p for p in command.params if isinstance(p.type, click.Path) and p.nargs == 1]
    inputs = [p for p in paths if p.name not in OUTPUT_PARAMS]
    outputs = [p for p in paths if p.name in OUTPUT_PARAMS]
    return inputs, outputs


def _argv_for(params: dict[click.Parameter, str]) -> list[str]:
    """Options as ``--opt value``, then arguments in their declared order."""
    argv: list[str] = []
    for param, value in params.items():
        if isinstance(param, click.Option):
            argv += [param.opts[0], value]
    for param, value in params.items():
        if isinstance(param, click.Argument):
            argv.append(value)
    return argv


def _output_name(param: click.Parameter) -> str:
    """A name the output parameter accepts (with its suffix, where it requires one)."""
    suffixes = getattr(param.type, "suffixes", ())
    return f"out-{param.name}{suffixes[0] if suffixes else ''}"


def _existing_inputs(command: click.Command, folder: Path) -> dict[click.Parameter, str]:
    """Every input path given something that exists (a folder, or an empty file where the
    parameter wants a file), every required output a path in ``folder``."""
    inputs, outputs = _path_params(command)
    given: dict[click.Parameter, str] = {}
    for param in inputs:
        if not param.required:
            continue
        target = folder / f"in-{param.name}"
        if param.type.file_okay and not param.type.dir_okay:
            target.touch()
        else:
            target.mkdir(exist_ok=True)
        given[param] = str(target)
    for param in outputs:
        if param.required:
            given[param] = str(folder / _output_name(param))
    return given


@pytest.mark.parametrize(("path", "command"), COMMANDS, ids=_ids(COMMANDS))
def test_help_exits_0_and_explains_the_command_and_every_option(
        path: tuple[str, ...], command: click.Command, cli: Cli) -> None:
    code, out, err = cli([*path, "--help"])
    assert code == 0, err
    assert out.startswith(f"Usage: roadsight {' '.join(path)}")
    assert (command.help or "").strip(), "the command has no description"
    assert command.help.strip().split("\n")[0].split()[0] in out
    undocumented = [p.opts[0] for p in command.params
                    if isinstance(p, click.Option) and not p.hidden and not (p.help or "").strip()]
    assert undocumented == [], f"options without help: {undocumented}"


@pytest.mark.parametrize(("path", "command"), COMMANDS, ids=_ids(COMMANDS))
def test_an_unknown_option_exits_2_with_one_error_line(
        path: tuple[str, ...], command: click.Command, cli: Cli) -> None:
    code, _, err = cli([*path, "--no-such-option"])
    assert code == 2
    assert "--no-such-option" in _error_line(err)


NUMERIC = [(path, command, param) for path, command in LEAVES for param in command.params
           if isinstance(param, click.Option)
           and isinstance(param.type, click.types.IntParamType | click.types.FloatParamType)]


@pytest.mark.parametrize(("path", "command", "param"), NUMERIC,
                         ids=[f"{' '.join(p)} {o.opts[0]}" for p, _, o in NUMERIC])
def test_a_number_option_given_text_exits_2_naming_the_option(
        path: tuple[str, ...], command: click.Command, param: click.Option, tmp_path: Path,
        cli: Cli) -> None:
    given = _existing_inputs(command, tmp_path)
    code, _, err = cli([*path, *_argv_for(given), param.opts[0], "three"])
    assert code == 2
    assert param.opts[0] in _error_line(err) or param.name in _error_line(err)


WITH_INPUTS = [(path, command) for path, command in LEAVES
               if _path_params(command)[0] and path[0] != "bench"]


@pytest.mark.parametrize(("path", "command"), WITH_INPUTS, ids=_ids(WITH_INPUTS))
def test_missing_inputs_exit_2_naming_the_path_and_write_no_output(
        path: tuple[str, ...], command: click.Command, tmp_path: Path,
        cli: Cli) -> None:
    inputs, outputs = _path_params(command)
    given = {param: str(tmp_path / "nowhere" / f"missing-{param.name}") for param in inputs}
    given.update({param: str(tmp_path / _output_name(param)) for param in outputs})
    code, _, err = cli([*path, *_argv_for(given)])
    assert code == 2, err
    assert "missing-" in _error_line(err), "the error should name the missing input"
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "outputs were created"


def _impossible_numbers(command: click.Command) -> list[tuple[click.Option, str]]:
    found = []
    for param in command.params:
        if not isinstance(param, click.Option):
            continue
        if param.name in COUNT_PARAMS and isinstance(param.type, click.types.IntParamType):
            found.append((param, "-3"))
        elif param.name in SHARE_PARAMS and isinstance(param.type, click.types.FloatParamType):
            found += [(param, "2"), (param, "-0.5")]
    return found


# Refusing a bad number takes no work; a command still busy after this is doing the work.
# Known bugs get less time: they are stopped once they have shown they do not refuse.
REFUSE_WITHIN_S = 10
KNOWN_BUG_WITHIN_S = 3
# Bugs found by the test below, by case id: (what the case raises now, what happens). All
# found so far are fixed; a new one is listed here with a strict xfail until it is.
KNOWN_BAD_NUMBERS: dict[str, tuple[type[BaseException], str]] = {}


def _impossible_cases() -> list[object]:
    cases = []
    for path, command in LEAVES:
        if _path_params(command)[0]:
            continue  # commands with inputs would fail on those first
        for param, value in _impossible_numbers(command):
            case_id = f"{' '.join(path)} {param.opts[0]} {value}"
            bug = KNOWN_BAD_NUMBERS.get(case_id)
            marks = [] if bug is None else [pytest.mark.xfail(
                strict=True, raises=(bug[0], TimeoutError), reason=bug[1])]
            within = REFUSE_WITHIN_S if bug is None else KNOWN_BUG_WITHIN_S
            cases.append(pytest.param(path, command, param, value, within, id=case_id,
                                      marks=marks))
    return cases


@pytest.mark.parametrize(("path", "command", "param", "value", "within_s"), _impossible_cases())
def test_an_impossible_count_or_share_exits_2_before_any_work(
        path: tuple[str, ...], command: click.Command, param: click.Option, value: str,
        within_s: int, tmp_path: Path, cli: Cli) -> None:
    _, outputs = _path_params(command)
    given = {p: str(tmp_path / _output_name(p)) for p in outputs}
    code, _, err = cli([*path, *_argv_for(given), param.opts[0], value],
                       deadline_s=within_s)
    assert code == 2, f"exit {code}: {err[-500:]}"
    line = _error_line(err)
    assert param.opts[0] in line or param.name in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "outputs were created"


OUTPUTS = [(path, command, param) for path, command in LEAVES for param in command.params
           if param.name in OUTPUT_PARAMS or isinstance(param.type, OutputPath)]
OUTPUT_IDS = [f"{' '.join(p)} {o.opts[0]}" for p, _, o in OUTPUTS]


@pytest.mark.parametrize(("path", "command", "param"), OUTPUTS, ids=OUTPUT_IDS)
def test_every_output_option_is_checked_when_the_command_line_is_parsed(
        path: tuple[str, ...], command: click.Command, param: click.Parameter) -> None:
    assert isinstance(param.type, OutputPath), (
        f"{param.opts[0]} names an output: give it roadsight.cli.paths.OutputPath with the kind"
        " it writes, so a wrong path is refused before any work")


def _wrong_outputs(tmp_path: Path) -> list[tuple[str, str, str]]:
    """(case, output path, a word the error must contain) for any kind of output."""
    (tmp_path / "a-file").write_text("x")
    (tmp_path / "a-folder").mkdir()
    return [("under a file", str(tmp_path / "a-file" / "x.json"), "is a file")]


@pytest.mark.parametrize(("path", "command", "param"), OUTPUTS, ids=OUTPUT_IDS)
def test_an_output_path_of_the_wrong_kind_exits_2_with_one_line_and_writes_nothing(
        path: tuple[str, ...], command: click.Command, param: click.Parameter, tmp_path: Path,
        cli: Cli) -> None:
    cases = _wrong_outputs(tmp_path)
    if not param.type.dir_okay:   # a file output given an existing folder
        cases.append(("a folder", str(tmp_path / "a-folder"), "is a directory"))
    if not param.type.file_okay:  # a folder output given an existing file
        cases.append(("a file", str(tmp_path / "a-file"), "is a file"))
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    for case, value, why in cases:
        # The output option comes first, so click converts it before complaining about the
        # required options this test does not give.
        code, _, err = cli([*path, param.opts[0], value])
        assert code == 2, f"{case}: exit {code}: {err[-500:]}"
        line = _error_line(err)
        assert param.opts[0] in line and why in line, f"{case}: {line}"
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
