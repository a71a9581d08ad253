"""Cross-validation over labelled roots: each root scored only by a model that never saw it,
all out-of-fold results in one evaluation, the baseline on the same folds."""

from __future__ import annotations

import dataclasses
import json
import shutil
import statistics
from pathlib import Path

import numpy as np
import pytest

from roadsight.core.config import apply_overrides
from roadsight.core.errors import RoadsightError
from roadsight.detect.config import DetectConfig
from roadsight.detect.crossval import (
    baseline_config,
    crossval,
    fold_plan,
    markdown_table,
    object_counts,
    pooled_ground_truth,
    table_of_files,
)
from roadsight.formats.kitti_object import write_split
from roadsight.metrics.kitti_object import evaluate_arrays, evaluate_frames

TINY_RUN = ["loop.steps=2", "loop.log_every=1", "loop.checkpoint_every=2", "loop.eval_every=0",
            "optim.batch_size=2", "data.val_max_frames=1"]


def renumbered(root: Path, first: int) -> Path:
    """Give a tiny root's frames the ids first, first + 1, ... (KITTI roots of one camera
    have distinct ids; the pooled evaluation needs them)."""
    ids = []
    for kind, ext in (("image_2", ".png"), ("label_2", ".txt")):
        files = sorted((root / "training" / kind).glob(f"*{ext}"))
        for i, path in enumerate(files):
            path.rename(path.with_name(f"{first + i:06d}{ext}.tmp"))
        for path in sorted((root / "training" / kind).glob("*.tmp")):
            path.rename(path.with_suffix(""))
    ids = [p.stem for p in sorted((root / "training" / "label_2").glob("*.txt"))]
    write_split(root / "ImageSets" / "train.txt", ids)
    write_split(root / "ImageSets" / "val.txt", ids)
    return root


@pytest.fixture
def two_roots(tmp_path, kitti_root_factory) -> list[Path]:
    a = kitti_root_factory(tmp_path / "a", 3, seed=1)
    b = renumbered(kitti_root_factory(tmp_path / "b", 2, seed=2), 10)
    return [a, b]


def test_folds_hold_each_root_out_once_and_refuse_shared_ids(tmp_path, two_roots,
                                                             kitti_root_factory) -> None:
    a, b = two_roots
    folds = fold_plan([a, b])
    assert [(f.train, f.held_out) for f in folds] == [([b], a), ([a], b)]
    with pytest.raises(RoadsightError, match="at least two --data roots"):
        fold_plan([a])
    with pytest.raises(RoadsightError, match="given twice"):
        fold_plan([a, a])
    clash = kitti_root_factory(tmp_path / "clash", 2, seed=3)
    with pytest.raises(RoadsightError, match="frame id 000000 is in both"):
        fold_plan([a, clash])


def test_pooled_out_of_fold_results_are_scored_once(tmp_path, two_roots, tiny_config) -> None:
    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()), TINY_RUN)
    cv = crossval(config, two_roots, tmp_path / "cv", name="tiny", progress=False)
    # Every frame of both roots has exactly one result file, from the fold that held it out.
    assert sorted(p.stem for p in (tmp_path / "cv" / "data").glob("*.txt")) == [
        "000000", "000001", "000002", "000010", "000011"]
    assert [f["trained_on"] for f in cv.folds] == [[str(two_roots[1])], [str(two_roots[0])]]
    assert [f["frames"] for f in cv.folds] == [3, 2]
    # The one evaluation is the devkit's over all labels of both roots.
    gt = pooled_ground_truth(two_roots)
    again = evaluate_frames(gt, tmp_path / "cv" / "data", classes=("Car",))
    assert again.classes["Car"]["moderate"].ap_r40 == pytest.approx(cv.ap("Car", "moderate"))
    cars = sum(int((labels.type == "Car").sum()) for _, labels in gt)
    # Every car is Moderate and Hard (25-44 px high, untruncated, unoccluded).
    assert cv.counts["Car"]["moderate"] == cv.counts["Car"]["hard"] == cars
    assert cv.counts["Pedestrian"]["moderate"] == 0
    saved = json.loads((tmp_path / "cv" / "cv.json").read_text())
    assert saved["counts"] == cv.counts and len(saved["folds"]) == 2
    # A finished fold is reused, not retrained.
    shutil.rmtree(tmp_path / "cv" / "data")
    mtime = (tmp_path / "cv" / "fold-0" / "checkpoints" / "last.pt").stat().st_mtime_ns
    crossval(config, two_roots, tmp_path / "cv", name="tiny", progress=False)
    assert (tmp_path / "cv" / "fold-0" / "checkpoints" / "last.pt").stat().st_mtime_ns == mtime
    # The config's post-processing scores the reused folds: at most one box per frame now.
    def most_rows() -> int:
        return max(len(p.read_text().splitlines())
                   for p in (tmp_path / "cv" / "data").glob("*.txt"))

    assert most_rows() > 1
    one = apply_overrides(config, ["model.postprocess.max_detections=1"])
    crossval(one, two_roots, tmp_path / "cv", name="tiny", progress=False)
    assert most_rows() == 1
    crossval(config, two_roots, tmp_path / "cv", name="tiny", progress=False)
    table = markdown_table([cv.to_json_dict()])
    assert table_of_files([tmp_path / "cv"]) == table
    easy = cv.counts["Car"]["easy"]
    assert f"Car AP\\|R40 E / M / H ({easy} / {cars} / {cars} objects)" in table


def test_zero_shot_scores_each_root_with_the_pretraining_its_fold_starts_from(
        tmp_path, two_roots, tiny_config, monkeypatch) -> None:
    from roadsight.core.checkpoint import load_checkpoint
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.train import kmeans_anchors

    monkeypatch.setenv("ROADSIGHT_CACHE", str(tmp_path / "cache"))
    model = tiny_config(anchors="null", anchors_k=2)
    config = apply_overrides(dataclasses.replace(DetectConfig(), model=model), [
        *TINY_RUN, "data.synthetic={frames: 8, seed: 1, randomize: 1, width: 192, height: 96, "
                   "share: 0.5, pretrain_steps: 1, anchors_from: data}"])
    cv = crossval(config, two_roots, tmp_path / "zs", zero_shot=True, progress=False)
    assert [f["trained_on"] for f in cv.folds] == [[], []]
    assert sorted(p.stem for p in (tmp_path / "zs" / "data").glob("*.txt")) == [
        "000000", "000001", "000002", "000010", "000011"]
    # Root a is scored by the pretraining on b's anchors and b by the one on a's: two models.
    models = [f["model"] for f in cv.folds]
    assert models[0] != models[1]
    for fold, other in zip(cv.folds, reversed(two_roots), strict=True):
        frames = DetectionFrames(other, model.classes, model.input_size, split="train")
        anchors = load_checkpoint(fold["model"])["config"]["model"]["anchors"]
        assert np.allclose(anchors, kmeans_anchors(frames, 2, seed=0)[1], atol=0.01)


def _labels_scored_as_detections(gt):
    """The devkit's evaluation of the labels against themselves (its n_gt is the count)."""
    labels = [lab for _, lab in gt]
    det = [dataclasses.replace(lab, score=np.ones(len(lab))) for lab in labels]
    return evaluate_arrays(labels, det, classes=("Car", "Pedestrian", "Cyclist"))


def test_object_counts_follow_the_devkit_difficulty_rules(two_roots) -> None:
    """An object truncated by 45 % counts for Hard only (the devkit allows 15 / 30 / 50 %)."""
    gt = pooled_ground_truth(two_roots)
    fid, labels = gt[0]
    labels = dataclasses.replace(labels, truncated=labels.truncated.copy())
    car = int(list(labels.type).index("Car"))
    labels.truncated[car] = 0.45
    base = object_counts(_labels_scored_as_detections(gt))
    changed = object_counts(_labels_scored_as_detections([(fid, labels), *gt[1:]]))
    assert changed["Car"]["moderate"] == base["Car"]["moderate"] - 1
    assert changed["Car"]["hard"] == base["Car"]["hard"]


def test_baseline_is_the_same_recipe_without_synthetic_frames() -> None:
    from roadsight.detect.config import load_detect_config

    preset = load_detect_config("kitti-fewshot-cpu")
    base = baseline_config(preset)
    assert preset.data.synthetic is not None and base.data.synthetic is None
    assert base.loop == preset.loop and base.optim == preset.optim
    assert base.data.augment == preset.data.augment and base.model == preset.model


def test_cli_refuses_one_root_with_one_line(tiny_kitti, tmp_path, capsys) -> None:
    from roadsight.cli.main import main

    with pytest.raises(SystemExit) as stop:
        main(["detect", "cv", "--data", str(tiny_kitti), "--out", str(tmp_path / "cv")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "at least two --data roots" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cv").exists()


def test_an_interrupted_fold_with_kmeans_anchors_continues_from_its_checkpoint(
        tmp_path, two_roots, tiny_config) -> None:
    from roadsight.core.checkpoint import load_checkpoint
    from roadsight.detect.train import train

    config = apply_overrides(
        dataclasses.replace(DetectConfig(), model=tiny_config(anchors="null", anchors_k=2)),
        TINY_RUN)
    fold = tmp_path / "cv" / "fold-0"
    # Stopped after one step: a checkpoint, no done.json. Its anchors were resolved by k-means
    # at its start, so the preset's `anchors: null` differs from the saved run's; the resume
    # must take the saved ones, not refuse (or, worse, run k-means again).
    interrupted = apply_overrides(config, ["loop.steps=1", "loop.checkpoint_every=1"])
    train(interrupted, fold_plan(two_roots)[0].train, fold, progress=False)
    saved = load_checkpoint(fold / "checkpoints" / "last.pt")
    assert saved["step"] == 1
    cv = crossval(config, two_roots, tmp_path / "cv", name="tiny", progress=False)
    resumed = load_checkpoint(cv.folds[0]["model"])
    assert resumed["step"] == 2
    assert resumed["config"]["model"]["anchors"] == saved["config"]["model"]["anchors"]


def _row(name: str, car_moderate: float, wall: float) -> dict:
    """A ``cv.json`` row with one Car Moderate AP and one fold, the rest zero."""
    counts = {c: {d: 1 for d in ("easy", "moderate", "hard")}
              for c in ("Car", "Pedestrian", "Cyclist")}
    cells = {"easy": {"ap_r40": 0.0}, "moderate": {"ap_r40": car_moderate},
             "hard": {"ap_r40": 0.0}}
    return {"name": name, "counts": counts, "folds": [{"train_wall_s": wall}],
            "kitti": {"classes": {"Car": cells}}}


def test_seed_summary_is_the_mean_and_sample_sd_of_every_cell() -> None:
    from roadsight.detect.crossval import seed_summary

    rows = [_row("s0", 20.0, 60.0), _row("s1", 30.0, 120.0), _row("s2", 40.0, 180.0)]
    mean, sd = seed_summary(rows, "recipe")
    assert mean["name"] == "recipe: mean of 3" and sd["name"] == "recipe: sd of 3"
    assert mean["kitti"]["classes"]["Car"]["moderate"]["ap_r40"] == pytest.approx(30.0)
    assert sd["kitti"]["classes"]["Car"]["moderate"]["ap_r40"] == pytest.approx(10.0)
    assert mean["kitti"]["classes"]["Pedestrian"]["hard"]["ap_r40"] == 0.0
    assert mean["folds"] == [{"train_wall_s": pytest.approx(120.0)}]
    table = markdown_table([*rows, mean, sd])
    assert "| recipe: mean of 3 | 0.00 / 30.00 / 0.00 |" in table
    assert "| recipe: sd of 3 | 0.00 / 10.00 / 0.00 |" in table
    # One run has a mean but no spread; runs on other frames are refused, not averaged.
    assert [r["name"] for r in seed_summary(rows[:1], "one")] == ["one: mean of 1"]
    other = _row("other", 50.0, 60.0)
    other["counts"]["Car"]["moderate"] = 2
    with pytest.raises(RoadsightError, match="other: scored on other frames"):
        seed_summary([rows[0], other], "recipe")


def test_seed_list_takes_ranges_and_refuses_repeats() -> None:
    import click

    from roadsight.cli.detect_cv import SeedList

    assert SeedList().convert("0-2,7", None, None) == [0, 1, 2, 7]
    assert SeedList().convert("5", None, None) == [5]
    for bad, why in (("1,1", "names a seed twice"), ("a", "not a seed"),
                     ("3-1", "ranges low-high"), ("0-1,1-2", "names a seed twice")):
        with pytest.raises(click.BadParameter, match=why):
            SeedList().convert(bad, None, None)


def test_cli_seeds_run_the_whole_cross_validation_and_its_baseline_once_per_seed(
        tmp_path, two_roots, capsys) -> None:
    from roadsight.cli.main import main
    from roadsight.core.checkpoint import load_checkpoint

    out = tmp_path / "cv"
    tiny = ["model.input_size=[96,48]", "model.classes=[Car]", "model.backbone.weights=null",
            "model.anchors=[[15,12],[25,18],[35,25]]", "data.synthetic=null", *TINY_RUN]
    with pytest.raises(SystemExit) as stop:
        main(["detect", "cv", "--config", "squeezenet-v1", "--data", str(two_roots[0]),
              "--data", str(two_roots[1]), "--out", str(out), "--seeds", "3,5",
              "--name", "tiny", *tiny])
    assert stop.value.code == 0
    rows = [json.loads((out / f"seed-{s}" / "cv.json").read_text()) for s in (3, 5)]
    for seed, row in zip((3, 5), rows, strict=True):
        assert row["name"] == f"tiny, seed {seed}"
        assert [load_checkpoint(f["model"])["config"]["seed"] for f in row["folds"]] == [seed] * 2
        assert (out / f"seed-{seed}" / "plots" / "pr_car.png").stat().st_size > 0
    table = (out / "table.md").read_text()
    assert table in capsys.readouterr().out
    mean = statistics.mean(r["kitti"]["classes"]["Car"]["moderate"]["ap_r40"] or 0.0
                           for r in rows)
    mean_row = next(line for line in table.splitlines() if line.startswith("| tiny: mean of 2 |"))
    assert mean_row.split(" | ")[1].split(" / ")[1] == f"{mean:.2f}"
    assert "| tiny: sd of 2 | " in table
    # Each seed's baseline sits in its folder; their summary follows the recipe's.
    assert json.loads((out / "seed-5" / "baseline" / "cv.json").read_text())["name"] == (
        "real frames alone, from scratch, seed 5")
    assert (out / "seed-5" / "baseline" / "plots" / "pr_car.png").exists()
    lines = [line.split(" | ")[0] for line in table.splitlines()[2:]]
    assert lines == ["| tiny, seed 3", "| tiny, seed 5", "| tiny: mean of 2", "| tiny: sd of 2",
                     "| real frames alone, from scratch, seed 3",
                     "| real frames alone, from scratch, seed 5",
                     "| real frames alone, from scratch: mean of 2",
                     "| real frames alone, from scratch: sd of 2"]
    # cv-table rebuilds the recipe's rows from the saved runs.
    with pytest.raises(SystemExit) as stop:
        main(["detect", "cv-table", str(out / "seed-3"), str(out / "seed-5"), "--summary",
              "tiny", "--out", str(tmp_path / "again.md")])
    assert stop.value.code == 0
    assert (tmp_path / "again.md").read_text().splitlines() == table.splitlines()[:6]


def test_cv_table_names_the_file_that_is_not_a_cv_json(tmp_path) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "cv.json").write_text('{"name": "half written",\n')
    with pytest.raises(RoadsightError, match=r"run/cv.json:2: not a cv.json"):
        table_of_files([tmp_path / "run"])
    with pytest.raises(RoadsightError, match=r"empty: no cv.json"):
        table_of_files([tmp_path / "empty"])


def test_cv_ensemble_merges_the_runs_fold_by_fold_and_scores_them_once(tmp_path, two_roots,
                                                                       tiny_config,
                                                                       kitti_root_factory
                                                                       ) -> None:
    from click.testing import CliRunner

    from roadsight.cli.main import main_group
    from roadsight.detect.crossval_ensemble import ensemble_crossval

    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()), TINY_RUN)
    a = crossval(config, two_roots, tmp_path / "a", name="a", progress=False)
    crossval(apply_overrides(config, ["seed=1"]), two_roots, tmp_path / "b", name="b",
             progress=False)
    both = ensemble_crossval([tmp_path / "a", tmp_path / "b"], tmp_path / "ab", name="ab")
    assert [f["models"] for f in both.folds] == [
        [str(tmp_path / run / f"fold-{k}" / "checkpoints" / "last.pt") for run in "ab"]
        for k in (0, 1)]
    assert [f["frames"] for f in both.folds] == [3, 2]
    assert sorted(p.stem for p in (tmp_path / "ab" / "data").glob("*.txt")) == [
        "000000", "000001", "000002", "000010", "000011"]
    again = evaluate_frames(pooled_ground_truth(two_roots), tmp_path / "ab" / "data",
                            classes=("Car",))
    assert again.classes["Car"]["moderate"].ap_r40 == pytest.approx(both.ap("Car", "moderate"))
    # A run merged with itself is the run: each box twice, NMS keeps one, the vote is the box.
    itself = ensemble_crossval([tmp_path / "a", tmp_path / "a"], tmp_path / "aa", name="aa")
    assert itself.ap("Car", "moderate") == pytest.approx(a.ap("Car", "moderate"))
    for path in sorted((tmp_path / "a" / "data").glob("*.txt")):
        assert (tmp_path / "aa" / "data" / path.name).read_text() == path.read_text()
    # Runs over other folds are refused, naming the run.
    other = [two_roots[0], renumbered(kitti_root_factory(tmp_path / "c", 2, seed=3), 20)]
    crossval(config, other, tmp_path / "c-run", name="c", progress=False)
    with pytest.raises(RoadsightError, match=r"c-run: held out .* an ensemble merges"):
        ensemble_crossval([tmp_path / "a", tmp_path / "c-run"], tmp_path / "ac", name="ac")
    text = CliRunner().invoke(main_group, ["detect", "cv-ensemble", str(tmp_path / "a"),
                                           str(tmp_path / "b"), "--out", str(tmp_path / "cli")],
                              catch_exceptions=False).output
    assert "| ensemble of 2 runs |" in text and "| a |" in text and "| b |" in text
    assert (tmp_path / "cli" / "table.md").read_text().strip() in text
