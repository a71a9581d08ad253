from __future__ import annotations

import json

import pytest

from roadsight.demo.runner import Stage, run_stages


def _stages(calls, fail_second=False):
    def first(folder):
        calls.append("first")
        (folder / "out.txt").write_text("1")
        return {"value": 1}

    def second(folder):
        calls.append("second")
        if fail_second:
            raise RuntimeError("stage crashed")
        return {"value": 2}

    return [Stage("first", "first stage", first, 1.0), Stage("second", "second", second, 1.0)]


def test_finished_stages_are_skipped_on_rerun_and_redone_with_force(tmp_path):
    calls = []
    run_stages(_stages(calls), tmp_path, echo=lambda _: None)
    outcomes = run_stages(_stages(calls), tmp_path, echo=lambda _: None)
    assert calls == ["first", "second"]
    assert [o.cached for o in outcomes] == [True, True]
    assert outcomes[1].summary == {"value": 2}
    run_stages(_stages(calls), tmp_path, force=True, echo=lambda _: None)
    assert calls == ["first", "second", "first", "second"]


def test_a_crashed_stage_is_not_marked_done_and_reruns(tmp_path):
    calls = []
    with pytest.raises(RuntimeError):
        run_stages(_stages(calls, fail_second=True), tmp_path, echo=lambda _: None)
    assert (tmp_path / "first" / "stage.json").exists()
    assert not (tmp_path / "second" / "stage.json").exists()
    outcomes = run_stages(_stages(calls), tmp_path, echo=lambda _: None)
    assert calls == ["first", "second", "second"]
    assert json.loads((tmp_path / "second" / "stage.json").read_text())["summary"] == {
        "value": 2}
    assert [o.cached for o in outcomes] == [True, False]
