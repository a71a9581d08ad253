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


def _seeded(calls, seed, steps=10):
    """synth (seeded) -> train (reads synth) and an independent stage; each returns its
    inputs, as a real stage's summary depends on them."""
    def synth(folder):
        calls.append("synth")
        return {"seed": seed}

    def train(folder):
        calls.append("train")
        return {"seed": seed, "steps": steps}

    def other(folder):
        calls.append("other")
        return {"value": 3}

    return [Stage("synth", "synth", synth, 1.0, config={"seed": seed}),
            Stage("train", "train", train, 1.0, config={"steps": steps}, needs=("synth",)),
            Stage("other", "other", other, 1.0)]


def test_a_new_seed_redoes_the_seeded_stage_and_every_stage_that_reads_it(tmp_path):
    calls, lines = [], []
    run_stages(_seeded(calls, seed=0), tmp_path, echo=lines.append)
    outcomes = run_stages(_seeded(calls, seed=1), tmp_path, echo=lines.append)
    assert calls == ["synth", "train", "other", "synth", "train"]
    assert [o.cached for o in outcomes] == [False, False, True]
    assert [o.summary.get("seed") for o in outcomes] == [1, 1, None]  # never seed 0's
    assert any("redone: inputs changed: seed 0 -> 1" in line for line in lines)
    assert any("redone: a stage it reads changed (synth)" in line for line in lines)
    again = run_stages(_seeded(calls, seed=1), tmp_path, echo=lines.append)
    assert len(calls) == 5 and all(o.cached for o in again)


def test_a_changed_budget_redoes_only_the_stage_it_configures(tmp_path):
    calls = []
    run_stages(_seeded(calls, seed=0, steps=10), tmp_path, echo=lambda _: None)
    outcomes = run_stages(_seeded(calls, seed=0, steps=99), tmp_path, echo=lambda _: None)
    assert calls[3:] == ["train"] and outcomes[1].summary == {"seed": 0, "steps": 99}
    marker = json.loads((tmp_path / "train" / "stage.json").read_text())
    assert marker["config"] == {"steps": 99}


def test_a_stage_finished_without_a_cache_key_is_redone(tmp_path):
    calls = []
    (tmp_path / "synth").mkdir()
    (tmp_path / "synth" / "stage.json").write_text(json.dumps(
        {"seconds": 1.0, "summary": {"seed": 0}}))  # written before stages had keys
    outcomes = run_stages(_seeded(calls, seed=1), tmp_path, echo=lambda _: None)
    assert calls == ["synth", "train", "other"] and outcomes[0].summary == {"seed": 1}


def test_a_stage_cannot_need_one_that_runs_after_it(tmp_path):
    late = [Stage("a", "a", lambda f: {}, 1.0, needs=("b",)), Stage("b", "b", lambda f: {}, 1.0)]
    with pytest.raises(ValueError, match="needs"):
        run_stages(late, tmp_path, echo=lambda _: None)


def test_time_left_is_corrected_by_the_measured_stages_and_skips_cached_ones():
    from roadsight.demo.runner import FACTOR_PRIOR_S as prior
    from roadsight.demo.runner import Eta

    eta = Eta([100.0, 100.0, 100.0], [True, True, True])
    assert eta.left() == 300.0 and eta.factor() == 1.0
    eta.measured[0] = 200.0  # took twice its estimate: the rest is expected to take longer
    factor = (200.0 + prior) / (100.0 + prior)
    assert eta.factor() == pytest.approx(factor) and 1.0 < factor < 2.0
    assert eta.left() == pytest.approx(200.0 * factor)
    assert eta.left(1, elapsed=5.0) == pytest.approx(2 * 100.0 * factor - 5.0)
    assert eta.left(1, elapsed=500.0) == pytest.approx(100.0 * factor)  # overrun adds nothing
    assert eta.done(elapsed=5.0) == 205.0
    cached = Eta([10.0, 10.0, 10.0], [True, False, True])
    assert cached.left() == 20.0
    quick = Eta([60.0, 600.0], [True, True], {0: 8.0})  # seconds of synthesis, then training
    assert quick.factor() > 0.6  # a short stage alone does not shrink the training's estimate
    slow = Eta([1.0, 10.0], [True, True], {0: 10000.0})
    assert slow.factor() == 4.0 and slow.left() == 40.0


def test_clock():
    from roadsight.demo.runner import clock

    assert clock(0) == "0:00" and clock(75.4) == "1:15" and clock(3725) == "1:02:05"


def test_live_line_shows_stage_elapsed_inner_bar_and_time_left():
    import io
    import time

    from tqdm import tqdm

    from roadsight.demo.runner import Eta, LiveDisplay

    out = io.StringIO()
    display = LiveDisplay(Eta([60.0, 120.0], [True, True]), 2, file=out, interval=0.01)
    display.start(0, "first stage")
    inner = tqdm(total=5, desc="inner work", file=io.StringIO())
    inner.update(3)
    deadline = time.monotonic() + 5
    while "inner work 3/5" not in out.getvalue() and time.monotonic() < deadline:
        time.sleep(0.01)  # the background thread redraws on its own
    inner.close()
    display.write("a log line")
    display.close()
    text = out.getvalue()
    assert "[1/2] first stage · stage 0:00 · inner work 3/5" in text
    assert "demo 3:00 left" in text or "demo 2:59 left" in text
    assert "a log line" in text


def test_live_display_on_a_run_and_plain_lines_otherwise(tmp_path, capsys):
    run_stages(_stages([]), tmp_path / "live", live=True)
    live = capsys.readouterr().err
    assert "[2/2] second · stage" in live and "left" in live
    lines = []
    run_stages(_stages([]), tmp_path / "plain", echo=lines.append)
    assert len(lines) == 4 and lines[0].startswith("[1/2] first stage (about 0:02 left")
    assert "second: 0:00 (estimate 0:01" in lines[3]
    run_stages(_stages([]), tmp_path / "plain", echo=lines.append)
    assert lines[4:] == ["[1/2] first stage: done before with the same inputs, skipped",
                         "[2/2] second: done before with the same inputs, skipped"]
