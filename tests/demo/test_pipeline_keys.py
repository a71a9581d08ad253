"""The demo's stage list keys every stage's cache on what determines its output."""

from __future__ import annotations

from pathlib import Path

from roadsight.demo.pipeline import BUDGETS, build_stages
from roadsight.demo.runner import stage_keys


def _keys(budget: str = "small", seed: int = 0, workers: int = 2) -> dict[str, str]:
    stages = build_stages(BUDGETS[budget], Path("unused"), seed, workers)
    return dict(zip((s.name for s in stages), stage_keys(stages), strict=True))


def test_every_stage_key_changes_with_the_seed() -> None:
    zero, one = _keys(seed=0), _keys(seed=1)
    # detector-eval and lane-keeping take no seed themselves: they change through the
    # stages they read (the detector and the steering models the seed trained).
    assert [name for name in zero if zero[name] == one[name]] == []


def test_every_stage_key_changes_with_the_budget() -> None:
    small, full = _keys("small"), _keys("full")
    assert [name for name in small if small[name] == full[name]] == []


def test_workers_change_the_speed_not_the_keys() -> None:
    assert _keys(workers=1) == _keys(workers=8)


def test_keys_follow_the_stages_each_stage_reads() -> None:
    stages = {s.name: s for s in build_stages(BUDGETS["small"], Path("unused"), 0, 2)}
    assert stages["detector-eval"].needs == ("synth-object", "detector-train")
    assert stages["lane-keeping"].needs == ("steering-table",)
    assert "synth-object" not in stages["synth-steering"].needs
