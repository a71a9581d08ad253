"""``roadsight demo``'s arguments are checked before any stage starts."""

from __future__ import annotations

from click.testing import CliRunner

from roadsight.cli.main import main_group


def test_out_naming_a_file_is_refused_before_any_stage(tmp_path) -> None:
    target = tmp_path / "report.txt"
    target.write_text("not a folder")
    result = CliRunner().invoke(main_group, ["demo", "--out", str(target)])
    assert result.exit_code == 2 and "is a file" in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert target.read_text() == "not a folder"
