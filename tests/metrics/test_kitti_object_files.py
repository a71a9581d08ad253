"""evaluate_kitti_object on folders: which frames take part, and what is an error."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_object import ObjectLabels, read_labels, read_results
from roadsight.metrics import kitti_object_batch
from roadsight.metrics.kitti_object import (
    evaluate_arrays,
    evaluate_frames,
    evaluate_kitti_object,
)


@pytest.fixture
def noisy(shared_data, tmp_path):
    """A writable copy of one golden detection set, and the shared label folder."""
    root = shared_data / "kitti_object"
    det = tmp_path / "det"
    shutil.copytree(root / "devkit_golden/noisy_seed12/det", det)
    return root / "training/label_2", det


def _ap(result):
    return {(c, d): cell.ap_r40 for c, cells in result.classes.items()
            for d, cell in cells.items()}


def test_frame_without_result_file_is_an_image_with_no_detections(noisy):
    label_dir, det_dir = noisy
    ids = sorted(p.stem for p in label_dir.glob("*.txt"))
    (det_dir / f"{ids[3]}.txt").unlink()
    gt = [read_labels(label_dir / f"{i}.txt") for i in ids]
    det = [ObjectLabels.empty(with_score=True) if i == ids[3]
           else read_results(det_dir / f"{i}.txt") for i in ids]
    assert _ap(evaluate_kitti_object(label_dir, det_dir)) == _ap(evaluate_arrays(gt, det))


def test_result_file_for_a_frame_without_ground_truth_is_an_error(noisy):
    label_dir, det_dir = noisy
    (det_dir / "999999.txt").write_text("")
    with pytest.raises(RoadsightError, match=r"999999\.txt: result file for a frame that has no"):
        evaluate_kitti_object(label_dir, det_dir)


def test_frames_restrict_the_evaluation_to_a_split(noisy):
    label_dir, det_dir = noisy
    ids = sorted(p.stem for p in label_dir.glob("*.txt"))[:7]
    gt = [read_labels(label_dir / f"{i}.txt") for i in ids]
    det = [read_results(det_dir / f"{i}.txt") if (det_dir / f"{i}.txt").exists()
           else ObjectLabels.empty(with_score=True) for i in ids]
    result = evaluate_kitti_object(label_dir, det_dir, frames=ids)
    assert result.n_frames == 7
    assert _ap(result) == _ap(evaluate_arrays(gt, det))


def test_integer_frame_ids_name_kitti_files(noisy):
    label_dir, det_dir = noisy
    assert (_ap(evaluate_kitti_object(label_dir, det_dir, frames=[0, 1, 2]))
            == _ap(evaluate_kitti_object(label_dir, det_dir, frames=["000000", "000001",
                                                                      "000002"])))


def test_split_frame_without_ground_truth_is_an_error(noisy):
    label_dir, det_dir = noisy
    with pytest.raises(RoadsightError, match="no ground truth for frame 424242"):
        evaluate_kitti_object(label_dir, det_dir, frames=["000000", "424242"])


def test_kitti_root_is_accepted_for_the_ground_truth(shared_data, noisy):
    label_dir, det_dir = noisy
    from_root = evaluate_kitti_object(shared_data / "kitti_object", det_dir)
    assert _ap(from_root) == _ap(evaluate_kitti_object(label_dir, det_dir))


def test_missing_result_folder_is_an_error(noisy, tmp_path):
    label_dir, _ = noisy
    with pytest.raises(RoadsightError, match="result folder not found"):
        evaluate_kitti_object(label_dir, tmp_path / "nowhere")


def test_empty_result_folder_evaluates_no_class(noisy, tmp_path):
    label_dir, _ = noisy
    (tmp_path / "none").mkdir()
    result = evaluate_kitti_object(label_dir, tmp_path / "none")
    assert result.classes == {}
    assert result.map_r40 == 0.0


def test_counts_are_taken_at_the_best_f1_threshold(noisy):
    label_dir, det_dir = noisy
    car = evaluate_kitti_object(label_dir, det_dir).classes["Car"]["moderate"]
    assert car.n_gt >= car.tp + car.fn
    assert car.score_threshold in car.thresholds
    assert np.all(car.recall[: len(car.thresholds)] > 0)


def test_pairs_computed_in_chunks_give_the_same_result(noisy, monkeypatch):
    """Frames are paired in chunks to bound memory; chunking must not change anything."""
    label_dir, det_dir = noisy
    whole = evaluate_kitti_object(label_dir, det_dir)
    monkeypatch.setattr(kitti_object_batch, "_PAIR_CHUNK", 50)
    chunked = evaluate_kitti_object(label_dir, det_dir)
    for name, cells in whole.classes.items():
        for difficulty, cell in cells.items():
            np.testing.assert_array_equal(cell.precision,
                                          chunked.classes[name][difficulty].precision)


def test_any_frame_source_can_be_evaluated_against_result_files(noisy):
    """(frame id, labels) pairs from elsewhere (e.g. tracking sequences) give the same."""
    label_dir, det_dir = noisy
    pairs = [(p.stem, read_labels(p)) for p in sorted(label_dir.glob("*.txt"))]
    assert _ap(evaluate_frames(pairs, det_dir)) == _ap(evaluate_kitti_object(label_dir, det_dir))
    with pytest.raises(RoadsightError, match="no ground truth"):
        evaluate_frames(pairs[:5], det_dir)
