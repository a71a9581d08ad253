"""``detect val``'s speed: pre-processing, network and post-processing timed apart."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from roadsight.cli.main import main_group
from roadsight.detect import evaluate
from roadsight.detect.evaluate import Timing


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class PhasedPredictor:
    """Each phase advances the fake clock by a known time: 2 ms, 30 ms, 5 ms per call."""

    classes = ("Car",)
    input_size = (48, 96)

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.synced = 0

    def preprocess(self, images):
        self.clock.now += 0.002
        return len(images)

    def infer(self, x):
        self.clock.now += 0.030
        return x

    def postprocess(self, raw, sizes):
        self.clock.now += 0.005
        return [{"boxes": np.zeros((0, 4)), "scores": np.zeros(0), "labels": np.zeros(0)}
                for _ in sizes]

    def synchronize(self) -> None:
        self.synced += 1


def test_each_phase_gets_its_own_time_per_image(monkeypatch) -> None:
    clock = FakeClock()
    monkeypatch.setattr(evaluate.time, "perf_counter", clock)
    predictor, timing = PhasedPredictor(clock), Timing()
    images = [np.zeros((10, 20, 3), np.uint8)] * 2
    for _ in range(3):
        assert len(timing.predict(predictor, images)) == 2
    speed = timing.summary()
    assert speed["preprocess_ms"] == pytest.approx(1.0)  # 2 ms for a batch of 2
    assert speed["inference_ms"] == pytest.approx(15.0)
    assert speed["postprocess_ms"] == pytest.approx(2.5)
    assert speed["fps"] == pytest.approx(1000 / 18.5)
    assert predictor.synced == 6  # after pre-processing and after the network, each batch
    line = evaluate.speed_line(speed, predictor.input_size)
    assert line.startswith("Speed: 1.0ms preprocess, 15.0ms inference, 2.5ms postprocess")
    assert "(1, 3, 48, 96)" in line


def test_the_phases_of_a_torch_predictor_give_what_calling_it_gives(tiny_config) -> None:
    import torch

    from roadsight.detect.model import build_detector
    from roadsight.detect.predictor import TorchPredictor

    torch.manual_seed(0)
    predictor = TorchPredictor(build_detector(tiny_config(**{
        "postprocess.score_threshold": 0.0}), weights=None))
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (60, 130, 3), dtype=np.uint8) for _ in range(2)]
    timed = Timing().predict(predictor, images)
    with torch.no_grad():  # the model's own eval-mode answer, one forward call
        x = torch.stack([torch.from_numpy(i).permute(2, 0, 1) / 255 for i in images])
        direct = predictor.model(x, original_sizes=[(60, 130)] * 2)
    for ours, theirs, called in zip(timed, direct, predictor(images), strict=True):
        assert len(ours["boxes"]) > 0
        for key in ("boxes", "scores", "labels"):
            np.testing.assert_array_equal(ours[key], called[key])
            np.testing.assert_allclose(ours[key], theirs[key].numpy(), atol=1e-5)


@pytest.fixture
def checkpoint(tmp_path: Path, tiny_config) -> Path:
    """An untrained tiny detector's checkpoint (speed and outputs do not need training)."""
    from roadsight.core.checkpoint import save_checkpoint
    from roadsight.core.config import config_to_dict
    from roadsight.detect.config import DetectConfig
    from roadsight.detect.model import build_detector

    config = tiny_config()
    save_checkpoint(tmp_path / "det.pt", task="detect",
                    config=config_to_dict(DetectConfig(model=config)),
                    model=build_detector(config, weights=None))
    return tmp_path / "det.pt"


def test_val_prints_the_three_phases_and_writes_them_to_val_json(tiny_kitti, checkpoint,
                                                                 tmp_path: Path) -> None:
    result = CliRunner().invoke(main_group, [
        "detect", "val", "--model", str(checkpoint), "--data", str(tiny_kitti),
        "--out", str(tmp_path / "out")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "ms preprocess, " in result.output and "ms inference, " in result.output
    assert "ms postprocess (decode + NMS) per image at shape (1, 3, 48, 96)" in result.output
    saved = json.loads((tmp_path / "out" / "val.json").read_text())
    speed = saved["speed"]
    assert {"load_ms", "preprocess_ms", "inference_ms", "postprocess_ms", "fps"} <= set(speed)
    assert all(speed[k] > 0 for k in ("preprocess_ms", "inference_ms", "postprocess_ms"))
    assert saved["frames"] == 6 and saved["input"] == "96x48"
    assert saved["model_size"]["parameters"] > 0 and "Car" in saved["kitti"]["classes"]


def test_val_on_a_split_that_is_missing_says_it_evaluates_every_frame(tiny_kitti,
                                                                      checkpoint) -> None:
    result = CliRunner().invoke(main_group, [
        "detect", "val", "--model", str(checkpoint), "--data", str(tiny_kitti),
        "--split", "vall", "--limit", "1"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "vall.txt not found: evaluating every frame" in result.stderr
    assert "(all)" in result.stdout
