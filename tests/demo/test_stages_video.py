"""The demo's temporal-detector stage on a tiny synthetic world and an untrained detector."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.demo.runner import StageOutcome
from roadsight.demo.stages_video import DOCUMENT_ROWS, HEADER, report_section, train_and_compare
from roadsight.detect.config import BackboneConfig, DetectConfig, ModelConfig
from roadsight.detect.model import build_detector
from roadsight.report.html import Report
from roadsight.synth.camera import Camera
from roadsight.synth.tracking_set import write_tracking_set


@pytest.fixture(scope="module")
def outcome(tmp_path_factory: pytest.TempPathFactory) -> StageOutcome:
    base = tmp_path_factory.mktemp("stage_video")
    write_tracking_set(base / "kitti", sequences=2, frames=5, seed=0,
                       camera=Camera.kitti(256, 80))
    torch.manual_seed(0)
    config = DetectConfig(model=ModelConfig(
        backbone=BackboneConfig(name="squeezenet_v1", taps=["fire9"], weights=None),
        classes=["Car", "Pedestrian", "Cyclist"], input_size=[128, 64],
        anchors=[[40.0, 30.0], [20.0, 15.0], [12.0, 30.0]]))
    checkpoint = base / "detector.pt"
    save_checkpoint(checkpoint, task="detect", config=config_to_dict(config),
                    model=build_detector(config.model, weights=None))
    folder = base / "video"
    folder.mkdir()
    summary = train_and_compare(folder, base / "kitti" / "training", checkpoint, seed=0,
                                steps=2, overrides=["data.clip_length=2",
                                                    "optim.batch_size=1", "model.top_k=16",
                                                    "model.hidden=16", "model.feature_dim=8"])
    return StageOutcome("video", "temporal detector", 1.0, False, summary, folder)


def test_summary_has_base_and_fd_rows_in_the_documents_columns(outcome: StageOutcome) -> None:
    summary = json.loads(json.dumps(outcome.summary))   # what stage.json will hold
    assert summary["variant"] == "F&D"
    assert [row[0] for row in summary["rows"]] == ["Base", "F&D"]
    assert all(len(row) == len(HEADER) for row in summary["rows"] + summary["document_rows"])
    assert summary["header"][:3] == ["model", "mAP|R40", "FPS"]
    assert summary["document_rows"] == DOCUMENT_ROWS
    assert summary["steps"] == 2
    assert summary["val_sequences"] == ["0001"] and summary["train_sequences"] == ["0000"]
    assert summary["val_frames"] == 5
    assert summary["delta_map"] == pytest.approx(summary["rows"][1][1] - summary["rows"][0][1],
                                                 abs=0.011)
    assert Path(summary["checkpoint"]).exists()
    assert all(Path(p).exists() for p in summary["plots"])


def test_section_renders_both_tables_and_the_comparability_note(outcome: StageOutcome) -> None:
    report = Report("test")
    report_section(report, outcome)
    page = report.render()
    assert page.count("<table>") == 2
    assert "89.30" in page and "85.60" in page      # the document's F&D and Base mAP
    assert "Not comparable" in page
    assert "<td>F&amp;D</td>" in page


def test_tracking_stage_tracks_the_temporal_models_detections(outcome: StageOutcome) -> None:
    from roadsight.demo.report import SECTIONS
    from roadsight.demo.stages_tracking import tracking_eval

    root = outcome.folder.parent / "kitti" / "training"
    folder = outcome.folder.parent / "tracking"
    summary = tracking_eval(folder, root, outcome.folder.parent / "detector.pt",
                            Path(outcome.summary["checkpoint"]), seed=0)
    sources = {row[0] for row in summary["tracking_rows"]}
    assert sources == {"detector alone (Base)", "temporal detector (F&D)",
                       "labels with misses, jitter, false positives"}
    assert {row[1] for row in summary["tracking_rows"]} == {
        "SORT", "ours (ByteTrack + OC-SORT recovery)"}
    # the clip is drawn from the temporal detector's detections, which the stage wrote
    assert (folder / "det-temporal" / "0001.txt").exists()
    assert Path(summary["clip"]).stat().st_size > 0 and summary["temporal"] == "F&D"
    report = Report("test")
    SECTIONS["tracking"](report, StageOutcome("tracking", "trackers", 1.0, False, summary,
                                              folder))
    assert "our tracker on the F&amp;D" in report.render()
