"""The demo's CarRacing stage on a tiny budget: the summary's shape and its report section."""

from __future__ import annotations

import json
from pathlib import Path

from PIL import Image

from roadsight.demo.runner import StageOutcome
from roadsight.demo.stages_carracing import CarRacingBudget, closed_loop, report_section
from roadsight.report.html import Report

TINY = CarRacingBudget(train_seeds=(3,), collect_steps=30, train_steps=2, eval_seeds=(1000,),
                       limit=20, max_steps=25, video_frames=4)


def test_closed_loop_stage_scores_model_and_expert_and_renders(tmp_path: Path) -> None:
    summary = closed_loop(tmp_path, seed=0, budget=TINY, progress=False)
    json.dumps(summary)  # the runner stores it in stage.json
    for driver in ("model", "expert"):
        scores = summary[driver]
        assert scores["episodes"] == 1
        assert 0 <= scores["completion_at_1000"] <= 100 and 0 <= scores["autonomy_pct"] <= 100
    # The expert stays on the road and gains tiles within 20 steps; a 2-step model need not.
    assert summary["expert"]["off_road_events"] == 0 and summary["expert"]["return_mean"] > 0
    assert [e["seed"] for e in summary["episodes"]] == [1000]
    assert summary["episodes"][0]["steps"] == 25
    assert set(summary["seconds"]) == {"collect", "train", "eval_model", "eval_expert"}
    assert summary["open_loop"]["mae"] >= 0
    with Image.open(summary["video"]) as gif:  # the 96x96 observations, enlarged twice
        # (Pillow merges identical consecutive frames: at most the 4 asked for.)
        assert gif.format == "GIF" and gif.size == (192, 192) and 2 <= gif.n_frames <= 4

    report = Report("t")
    report_section(report, StageOutcome("carracing", "CarRacing", 1.0, False, summary,
                                        tmp_path))
    page = report.render()
    assert "Closed loop: CarRacing-v3 on held-out tracks" in page
    assert page.count("<tr>") == 3  # header, model, expert
    assert "expert (privileged)" in page and "data:image/gif;base64," in page
    assert "Udacity simulator" in page
    assert "tiles at 25 %" in page  # driven past the limit: completion there too
