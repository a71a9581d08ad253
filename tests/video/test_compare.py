"""Table 4.1 over seeds and tracking on its detections, end to end on a tiny world."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_tracking import KittiTrackingRoot, read_tracking_results
from roadsight.video.compare import VariantScores, _summary, compare_variants, format_table

SMALL = ["data.clip_length=2", "optim.batch_size=1", "loop.eval_every=0", "model.top_k=16",
         "model.hidden=16", "model.feature_dim=8", "data.cached_views=2"]


def test_gain_counts_as_evidence_only_beyond_the_seed_spread() -> None:
    cells = {"Car/moderate": [10.0]}
    scores = {
        "Base": VariantScores("Base", [], [10.0], [5.0], cells),
        "D": VariantScores("D", [0, 1, 2], [11.0, 13.0, 12.0], [4.0] * 3,
                           {"Car/moderate": [11.0, 13.0, 12.0]}),   # +2.0, std 1.0
        "F": VariantScores("F", [0, 1, 2], [8.0, 14.0, 11.0], [4.0] * 3,
                           {"Car/moderate": [8.0, 14.0, 11.0]}),    # +1.0, std 3.0
    }
    summary = _summary(scores, {"Car/moderate": 30}, 600, ["0001"], [0, 1, 2])
    rows = {r["variant"]: r for r in summary["rows"]}
    assert rows["D"]["map_r40"] == [12.0, 1.0] and rows["D"]["gain_over_base"] == 2.0
    assert rows["D"]["gain_exceeds_spread"] is True
    assert rows["F"]["gain_exceeds_spread"] is False
    assert rows["Base"]["gain_exceeds_spread"] is None
    assert summary["order_by_map"] == ["D", "F", "Base"]
    assert summary["cells_under_41_objects"] == ["Car/moderate"]
    assert "12.00±1.00" in format_table(summary)


def test_a_single_seed_gain_is_not_called_beyond_its_spread() -> None:
    # One seed's std reads 0, so any positive gain would "exceed" it: that is no evidence.
    scores = {"Base": VariantScores("Base", [], [10.0], [5.0], {"Car/moderate": [10.0]}),
              "convlstm": VariantScores("convlstm", [0], [10.5], [4.0],
                                        {"Car/moderate": [10.5]})}
    summary = _summary(scores, {"Car/moderate": 50}, 600, ["0001"], [0])
    row = next(r for r in summary["rows"] if r["variant"] == "convlstm")
    assert row["gain_over_base"] == 0.5 and row["gain_exceeds_spread"] is None
    line = next(x for x in format_table(summary).splitlines() if x.startswith("convlstm"))
    assert "1 seed" in line and "yes" not in line


def test_unknown_variant_is_refused_before_any_training(tiny_tracking: Path,
                                                        tiny_detector_checkpoint: Path,
                                                        tmp_path: Path) -> None:
    with pytest.raises(RoadsightError, match="unknown variant"):
        compare_variants(tiny_detector_checkpoint, tiny_tracking, tmp_path, ["LSTM9"])
    assert not any(tmp_path.iterdir())


def test_convlstm_on_a_two_tap_detector_is_refused_before_any_training(
        tiny_tracking: Path, tiny_detect_config, tmp_path: Path) -> None:
    import torch

    from roadsight.core.checkpoint import save_checkpoint
    from roadsight.core.config import apply_overrides, config_to_dict
    from roadsight.detect.model import build_detector

    config = apply_overrides(tiny_detect_config, ["model.backbone.taps=[fire9,fire5]"])
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "two.pt", task="detect", config=config_to_dict(config),
                    model=build_detector(config.model, weights=None))
    with pytest.raises(RoadsightError, match="one-tap detector"):
        compare_variants(tmp_path / "two.pt", tiny_tracking, tmp_path / "out", ["D", "convlstm"])
    assert not (tmp_path / "out" / "runs").exists()  # D was not trained first


def test_compare_trains_each_seed_and_writes_trackable_detections(
        tiny_tracking: Path, tiny_detector_checkpoint: Path, tmp_path: Path) -> None:
    from roadsight.track.compare import compare_trackers, format_rows

    summary = compare_variants(tiny_detector_checkpoint, tiny_tracking, tmp_path, ["D"],
                               seeds=[0, 1], steps=2, overrides=SMALL, progress=False)
    rows = {r["variant"]: r for r in summary["rows"]}
    assert rows["D"]["seeds"] == [0, 1] and summary["steps"] == 2
    assert json.loads((tmp_path / "compare.json").read_text()) == summary
    for run in ("D-s0", "D-s1"):
        assert (tmp_path / "runs" / run / "checkpoints" / "last.pt").exists()
    seqmap = KittiTrackingRoot(tiny_tracking).seqmap_path("val")
    for folder in ("base", "D-s0", "D-s1"):
        # one result file per val sequence, readable as KITTI tracking results
        read_tracking_results(tmp_path / "detections" / folder / "0001.txt")
    tracked = compare_trackers(tmp_path / "detections", tiny_tracking, seqmap,
                               tmp_path / "tracks", classes=("car",))
    seen = {(r["detections"], r["tracker"]): r["runs"] for r in tracked["rows"]}
    assert seen == {("base", "sort"): 1, ("base", "bytetrack"): 1, ("D", "sort"): 2,
                    ("D", "bytetrack"): 2}
    assert {m["detections"] for m in tracked["margins"]} == {"base", "D"}
    assert "bytetrack - sort" in format_rows(tracked)


def test_compare_commands_refuse_bad_input_in_one_line(tiny_tracking: Path,
                                                       tiny_detector_checkpoint: Path,
                                                       tmp_path: Path, capsys) -> None:
    from roadsight.cli.main import main

    def run(argv: list[str]) -> tuple[int, str]:
        with pytest.raises(SystemExit) as stop:
            main(argv)
        err = capsys.readouterr().err
        assert "Traceback" not in err
        return stop.value.code, err

    code, err = run(["video", "compare", "--detector", str(tiny_detector_checkpoint), "--data",
                     str(tiny_tracking), "--seeds", "0,one", "--out", str(tmp_path / "c")])
    assert code == 2 and "comma-separated integers" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = run(["track", "compare", "--det-root", str(empty), "--gt", str(tiny_tracking),
                     "--seqmap", str(KittiTrackingRoot(tiny_tracking).seqmap_path("val")),
                     "--out", str(tmp_path / "t")])
    assert code == 2 and "no detection folders" in err and len(err.strip().splitlines()) == 1


def test_a_shared_training_cache_trains_the_same_weights(tiny_tracking: Path,
                                                         tiny_detector_checkpoint: Path,
                                                         tmp_path: Path) -> None:
    """`video compare` builds one cache per seed for all variants: it must change nothing."""
    import torch

    from roadsight.core.checkpoint import load_checkpoint
    from roadsight.core.config import apply_overrides
    from roadsight.video.config import load_video_config
    from roadsight.video.model import TemporalDetector
    from roadsight.video.train import (
        build_cache,
        load_frozen_detector,
        train,
        train_clips,
    )

    config = apply_overrides(load_video_config("fd"), [*SMALL, "loop.steps=3", "seed=4"])
    own, _ = train(config, tiny_detector_checkpoint, tiny_tracking, tmp_path / "own",
                   progress=False, validate=False)
    detector, detector_config = load_frozen_detector(tiny_detector_checkpoint)
    cache = build_cache(config, TemporalDetector(detector, config.model),
                        train_clips(config, detector_config, tiny_tracking), progress=False)
    shared, _ = train(config, tiny_detector_checkpoint, tiny_tracking, tmp_path / "shared",
                      progress=False, validate=False, cache=cache)
    a, b = load_checkpoint(own.last_path)["model"], load_checkpoint(shared.last_path)["model"]
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not (tmp_path / "own" / "checkpoints" / "best.pt").exists()  # validate=False


def test_a_cache_lent_plain_frames_equals_one_built_from_scratch(
        tiny_tracking: Path, tiny_detector_checkpoint: Path) -> None:
    import torch

    from roadsight.core.config import apply_overrides
    from roadsight.video.config import load_video_config
    from roadsight.video.model import TemporalDetector
    from roadsight.video.train import build_cache, load_frozen_detector, train_clips

    detector, detector_config = load_frozen_detector(tiny_detector_checkpoint)

    def cache(seed: int, lender=None):
        config = apply_overrides(load_video_config("fd"), [*SMALL, f"seed={seed}"])
        return build_cache(config, TemporalDetector(detector, config.model),
                           train_clips(config, detector_config, tiny_tracking),
                           progress=False, plain_from=lender)

    first = cache(0)
    lent, fresh = cache(1, lender=first), cache(1)
    assert lent.frames.keys() == fresh.frames.keys()
    assert {k[2] for k in fresh.frames} == {0, 1}
    for key, obs in fresh.frames.items():
        assert torch.equal(lent.frames[key].features, obs.features)
        assert torch.equal(lent.frames[key].target["boxes"], obs.target["boxes"])
    # view 0 was lent (the same objects), view 1 was observed for seed 1 (not seed 0's)
    plain = next(k for k in fresh.frames if k[2] == 0)
    augmented = next(k for k in fresh.frames if k[2] == 1)
    assert lent.frames[plain] is first.frames[plain]
    assert not torch.equal(first.frames[augmented].features, lent.frames[augmented].features)


def test_the_next_seeds_cache_borrows_the_previous_seeds_plain_frames(
        tiny_tracking: Path, tiny_detector_checkpoint: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import roadsight.video.train as video_train

    lenders = []
    build = video_train.build_cache

    def spy(*args, **kwargs):
        lenders.append(kwargs.get("plain_from"))
        return build(*args, **kwargs)

    monkeypatch.setattr(video_train, "build_cache", spy)
    compare_variants(tiny_detector_checkpoint, tiny_tracking, tmp_path, ["D"], seeds=[0, 1],
                     steps=2, overrides=SMALL, progress=False)
    assert len(lenders) == 2 and lenders[0] is None and lenders[1] is not None
