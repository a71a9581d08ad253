"""Per-class thresholds: a tracker per class, settings files, and fitting them on HOTA."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from roadsight.cli.main import main, main_group
from roadsight.core.config import save_config
from roadsight.core.errors import ConfigError
from roadsight.formats.kitti_tracking import (
    SeqmapEntry,
    TrackingLabels,
    read_tracking_labels,
    read_tracking_results,
    write_seqmap,
    write_tracking_results,
)
from roadsight.track.fit import fit_thresholds, threshold_grid
from roadsight.track.per_class import PerClassTracker
from roadsight.track.perturb import PerturbConfig, perturb_sequence
from roadsight.track.runner import build_tracker, track_sequence
from roadsight.track.settings import TrackerSettings, load_tracker_settings

SEQ, FRAMES = "0002", 233   # real KITTI labels with cars, pedestrians and cyclists


@pytest.fixture(scope="module")
def detections(shared_data: Path) -> TrackingLabels:
    """Imperfect detections of a real sequence: misses, jitter, false positives."""
    labels = read_tracking_labels(shared_data / f"kitti_tracking/training/label_02/{SEQ}.txt")
    return perturb_sequence(labels, PerturbConfig(), np.random.default_rng(4))


def _tracks_by_identity(tracks: TrackingLabels) -> set[tuple]:
    """Each track as (class, its (frame, box) rows): equal sets = equal tracks, ids aside."""
    out = set()
    for track_id in np.unique(tracks.track_id):
        rows = tracks.select(tracks.track_id == track_id)
        out.add((str(rows.type[0]), tuple((int(f), *np.round(b, 6)) for f, b in
                                          zip(rows.frame, rows.bbox, strict=True))))
    return out


@pytest.mark.parametrize("name", ["sort", "bytetrack"])
def test_one_tracker_per_class_gives_the_single_trackers_tracks(detections, name) -> None:
    """Association is gated by class, so splitting by class changes nothing but the ids."""
    single = track_sequence(build_tracker(name), detections, FRAMES)
    split = track_sequence(PerClassTracker({"Car": build_tracker(name)},
                                           lambda: build_tracker(name)), detections, FRAMES)
    assert len(split) == len(single) > 0
    assert _tracks_by_identity(split) == _tracks_by_identity(single)
    assert len(set(np.unique(split.type))) >= 3   # cars, pedestrians, cyclists all tracked


def test_a_class_first_seen_late_is_tracked_as_if_present_from_frame_zero(detections) -> None:
    """SORT reports a new track at once in the first min_hits frames: frames must be counted."""
    late = detections.select((detections.type != "Pedestrian") | (detections.frame >= 1))
    single = track_sequence(build_tracker("sort"), late, FRAMES)
    split = track_sequence(PerClassTracker({}, lambda: build_tracker("sort")), late, FRAMES)
    assert _tracks_by_identity(split) == _tracks_by_identity(single)


def test_ids_are_unique_across_classes_and_count_from_zero(detections) -> None:
    tracks = track_sequence(PerClassTracker({"Car": build_tracker("bytetrack")},
                                            lambda: build_tracker("bytetrack")),
                            detections, FRAMES)
    ids = np.unique(tracks.track_id)
    np.testing.assert_array_equal(ids, np.arange(len(ids)))
    for track_id in ids:
        assert len(set(tracks.type[tracks.track_id == track_id])) == 1


def test_each_class_gets_its_own_threshold(detections) -> None:
    """A cyclist threshold above every score silences cyclists and nothing else."""
    per_class = TrackerSettings("sort", classes={"Cyclist": {"min_score": 1.5}}).build()
    tracks = track_sequence(per_class, detections, FRAMES)
    plain = track_sequence(build_tracker("sort"), detections, FRAMES)
    assert not (tracks.type == "Cyclist").any() and (plain.type == "Cyclist").any()
    keep = plain.type != "Cyclist"
    assert _tracks_by_identity(tracks) == _tracks_by_identity(plain.select(keep))


def test_settings_file_round_trip_and_errors_name_the_file(tmp_path: Path) -> None:
    settings = TrackerSettings("bytetrack", settings={"lost_buffer": 20},
                               classes={"Car": {"high_score": 0.55}})
    path = tmp_path / "ours.yaml"
    save_config(settings, path)
    assert load_tracker_settings(path) == settings
    assert isinstance(settings.build(), PerClassTracker)
    assert not isinstance(TrackerSettings("sort").build(), PerClassTracker)

    path.write_text("tracker: bytetrack\nclasses:\n  Car: {high_scor: 0.5}\n")
    with pytest.raises(ConfigError, match=r"ours\.yaml: classes\.Car: .*high_scor"):
        load_tracker_settings(path)
    path.write_text("tracker: deepsort\n")
    with pytest.raises(ConfigError, match=r"ours\.yaml: tracker 'deepsort'"):
        load_tracker_settings(path)
    path.write_text("tracker: sort\nclasses:\n  Car: {min_score: high}\n")
    with pytest.raises(ConfigError, match="expected a number"):
        load_tracker_settings(path)


def test_set_overrides_every_class() -> None:
    settings = TrackerSettings("sort", classes={"Car": {"min_score": 0.3}})
    changed = settings.with_settings({"min_score": 0.6})
    assert changed.settings == {"min_score": 0.6} and changed.classes == {"Car": {}}


def test_bytetrack_grid_holds_the_published_defaults_and_no_inverted_band() -> None:
    grid = threshold_grid("bytetrack")
    assert {"high_score": 0.5, "low_score": 0.1, "new_track_score": 0.6} in grid
    assert all(p["low_score"] <= p["high_score"] <= p["new_track_score"] for p in grid)
    assert len({tuple(p.values()) for p in grid}) == len(grid)
    assert {"min_score": 0.5} in threshold_grid("sort")


@pytest.fixture()
def calibrated(tmp_path: Path, shared_data: Path, detections) -> tuple[Path, Path, Path]:
    """Detections whose pedestrians score 0.35 and whose cars come with 0.45 false boxes."""
    det = detections.select(np.isin(detections.type, ["Car", "Pedestrian"]))
    scores = np.where(det.type == "Pedestrian", 0.35, 0.9)
    rng = np.random.default_rng(1)
    n_false = 400
    false = det.select(rng.integers(0, len(det), n_false))
    corner = np.column_stack([rng.uniform(0, 1000, n_false), rng.uniform(150, 250, n_false)])
    false = replace(false, type=np.full(n_false, "Car"), frame=rng.integers(0, FRAMES, n_false),
                    bbox=np.hstack([corner, corner]) + np.array([0.0, 0.0, 80.0, 60.0]))
    det = TrackingLabels.concat([replace(det, score=scores),
                                 replace(false, score=np.full(n_false, 0.45))])
    write_tracking_results(tmp_path / "det" / f"{SEQ}.txt", det)
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry(SEQ, 0, FRAMES)])
    return tmp_path / "det", shared_data / "kitti_tracking", tmp_path / "seqmap"


def test_fit_picks_each_classes_threshold_from_its_score_scale(calibrated) -> None:
    det, gt, seqmap = calibrated
    fitted = fit_thresholds(det, gt, seqmap, "sort", progress=False)
    assert fitted.classes["Car"]["min_score"] == 0.5        # above the 0.45 false boxes
    assert fitted.classes["Pedestrian"]["min_score"] <= 0.3  # below the pedestrians' 0.35
    grid = fitted.fitted["grid"]
    assert len(grid) == len(threshold_grid("sort"))
    best_car = max(p["HOTA_car"] for p in grid)
    memory = fitted.fitted["memory"]   # the second stage starts from the best grid point
    assert memory[0]["max_age"] == 1 and memory[0]["HOTA_car"] == best_car
    assert fitted.fitted["chosen"]["Car"]["HOTA"] == max(r["HOTA_car"] for r in memory)
    at_default = next(p for p in grid if p["min_score"] == 0.5)
    assert max(p["HOTA_pedestrian"] for p in grid) > at_default["HOTA_pedestrian"] + 10


def test_fit_and_run_commands(calibrated, tmp_path: Path, capsys) -> None:
    det, gt, seqmap = calibrated
    runner = CliRunner()
    fitted = runner.invoke(main_group, ["track", "fit", "--det", str(det), "--gt", str(gt),
                                        "--seqmap", str(seqmap), "--tracker", "sort",
                                        "--out", str(tmp_path / "sort.yaml")])
    assert fitted.exit_code == 0, fitted.output
    assert "Pedestrian" in fitted.output
    written = yaml.safe_load((tmp_path / "sort.yaml").read_text())
    assert written["classes"]["Car"]["min_score"] == 0.5

    run = runner.invoke(main_group, ["track", "run", "--det", str(det), "--out",
                                     str(tmp_path / "tracks"), "--tracker-config",
                                     str(tmp_path / "sort.yaml")])
    assert run.exit_code == 0, run.output
    tracks = read_tracking_results(tmp_path / "tracks" / f"{SEQ}.txt", n_frames=FRAMES)
    assert (tracks.type == "Pedestrian").any()   # 0.35 passes the fitted threshold
    assert (tracks.score[tracks.type == "Car"] > 0.5).all()

    with pytest.raises(SystemExit) as stop:
        main(["track", "run", "--det", str(det), "--out", str(tmp_path / "t2"), "--tracker",
              "bytetrack", "--tracker-config", str(tmp_path / "sort.yaml")])
    assert stop.value.code != 0
    assert "contradicts" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main(["track", "eval", "--det", str(det), "--gt", str(gt), "--seqmap", str(seqmap),
              "--trackers", "bytetrack", "--tracker-config", str(tmp_path / "sort.yaml")])
    assert stop.value.code != 0
    assert "does not run" in capsys.readouterr().err
    assert not (tmp_path / "t2").exists()


def test_compare_fits_each_detectors_thresholds_on_its_training_detections(
        calibrated, tmp_path: Path) -> None:
    from roadsight.core.errors import RoadsightError
    from roadsight.track.compare import compare_trackers

    det, gt, seqmap = calibrated
    root, fit_root = tmp_path / "val", tmp_path / "train"
    (root / "base").mkdir(parents=True)
    (fit_root / "base").mkdir(parents=True)
    for target in (root / "base", fit_root / "base"):
        (target / f"{SEQ}.txt").write_bytes((det / f"{SEQ}.txt").read_bytes())
    summary = compare_trackers(root, gt, seqmap, tmp_path / "out", ("sort",),
                               fit_root=fit_root, fit_seqmap=seqmap)
    assert summary["tracker_settings"]["base"]["sort"]["Pedestrian"]["min_score"] <= 0.3
    assert load_tracker_settings(tmp_path / "out/base/sort.yaml").classes["Car"][
        "min_score"] == 0.5
    pedestrian = next(r for r in summary["rows"] if r["class"] == "pedestrian")
    default = compare_trackers(root, gt, seqmap, tmp_path / "out-default", ("sort",))
    default_pedestrian = next(r for r in default["rows"] if r["class"] == "pedestrian")
    assert pedestrian["HOTA"][0] > default_pedestrian["HOTA"][0] + 10

    (root / "D-s0").mkdir()
    with pytest.raises(RoadsightError, match="no training detections for D-s0"):
        compare_trackers(root, gt, seqmap, tmp_path / "out2", ("sort",),
                         fit_root=fit_root, fit_seqmap=seqmap)
    assert not (tmp_path / "out2").exists()


def test_fit_then_fits_each_classes_memory_at_its_thresholds_and_keeps_ties_at_the_default(
        calibrated) -> None:
    det, gt, seqmap = calibrated
    fitted = fit_thresholds(det, gt, seqmap, "bytetrack", grid=[
        {"high_score": 0.5, "low_score": 0.5, "new_track_score": 0.5},
        {"high_score": 0.3, "low_score": 0.3, "new_track_score": 0.3}], memory=(0,),
        workers=2, progress=False)
    rows = fitted.fitted["memory"]
    assert [r["lost_buffer"] for r in rows] == [30, 0]   # the tracker's own 30 comes first
    for cls in ("Car", "Pedestrian"):
        chosen = fitted.fitted["chosen"][cls]
        first_stage = max(p[f"HOTA_{cls.lower()}"] for p in fitted.fitted["grid"])
        assert rows[0][f"HOTA_{cls.lower()}"] == first_stage   # the default row is stage one's
        best = max(rows, key=lambda r: r[f"HOTA_{cls.lower()}"])
        assert chosen["HOTA"] == best[f"HOTA_{cls.lower()}"] >= first_stage
        assert fitted.classes[cls]["lost_buffer"] == chosen["lost_buffer"]
        if rows[1][f"HOTA_{cls.lower()}"] <= rows[0][f"HOTA_{cls.lower()}"]:
            assert chosen["lost_buffer"] == 30
    # The pedestrians' threshold is below their 0.35 scores, the cars' above the false boxes.
    assert fitted.classes["Pedestrian"]["high_score"] == 0.3
    assert fitted.classes["Car"]["high_score"] == 0.5
    # A memory fixed by --set is not fitted.
    fixed = fit_thresholds(det, gt, seqmap, "sort", base={"max_age": 2}, grid=[{"min_score": 0.5}],
                           progress=False)
    assert "memory" not in fixed.fitted and fixed.settings == {"max_age": 2}


def test_the_grid_spans_0_1_to_0_9_for_both_trackers_and_no_birth_above_the_top() -> None:
    sort = [p["min_score"] for p in threshold_grid("sort")]
    assert (min(sort), max(sort)) == (0.1, 0.9)
    ours = threshold_grid("bytetrack")
    assert min(p["low_score"] for p in ours) == 0.1
    assert max(p["high_score"] for p in ours) == 0.9
    assert max(p["new_track_score"] for p in ours) == 0.9
