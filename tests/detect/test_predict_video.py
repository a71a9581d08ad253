"""``detect predict`` on a video and on a folder of frames: results per frame, one drawn mp4."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from roadsight.cli.main import main, main_group
from roadsight.formats.video import read_video
from roadsight.report.video import write_mp4

W, H, N = 120, 64, 5


def _clip(n: int = N) -> list[np.ndarray]:
    frames = []
    for t in range(n):
        rgb = np.full((H, W, 3), 90, np.uint8)
        rgb[20:44, 10 + 12 * t:50 + 12 * t] = (220, 30, 30)
        frames.append(rgb)
    return frames


@pytest.fixture
def detector(tmp_path, tiny_config) -> Path:
    """An untrained tiny detector that keeps every score (so boxes are drawn)."""
    import torch

    from roadsight.core.checkpoint import save_checkpoint
    from roadsight.core.config import config_to_dict
    from roadsight.detect.config import DetectConfig
    from roadsight.detect.model import build_detector

    torch.manual_seed(0)
    config = tiny_config(**{"postprocess.score_threshold": 0.0})
    path = tmp_path / "det.pt"
    save_checkpoint(path, task="detect", config=config_to_dict(DetectConfig(model=config)),
                    model=build_detector(config, weights=None))
    return path


def run(*args: str) -> str:
    result = CliRunner().invoke(main_group, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def test_a_video_gives_results_per_frame_and_an_annotated_video(detector, tmp_path) -> None:
    source = tmp_path / "drive.mp4"
    write_mp4(_clip(), source, fps=10)
    text = run("detect", "predict", "--model", str(detector), str(source),
               "--out", str(tmp_path / "out"), "--draw-score", "0")
    assert f"{N} frames" in text and str(tmp_path / "out" / "drive.mp4") in text
    assert sorted(p.name for p in (tmp_path / "out" / "data").iterdir()) == [
        f"{i:06d}.txt" for i in range(N)]
    assert not (tmp_path / "out" / "images").exists()  # the drawing is the video
    original = list(read_video(source))
    drawn = list(read_video(tmp_path / "out" / "drive.mp4"))
    assert len(drawn) == N and drawn[0].shape == (H, W, 3)
    # Boxes are drawn in every frame: far more than the codec's own error changes.
    assert all(np.abs(a.astype(int) - b).max() > 100 for a, b in zip(original, drawn,
                                                                       strict=True))


def test_a_folder_of_frames_can_be_written_as_a_video_too(detector, tmp_path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for t, rgb in enumerate(_clip()):
        Image.fromarray(rgb).save(folder / f"{t:06d}.png")
    text = run("detect", "predict", "--model", str(detector), str(folder), "--out",
               str(tmp_path / "out"), "--video", str(tmp_path / "seq.mp4"), "--fps", "5")
    assert f"{N} images" in text
    assert len(list((tmp_path / "out" / "images").glob("*.png"))) == N
    assert len(list(read_video(tmp_path / "seq.mp4"))) == N


@pytest.mark.parametrize("case", ["not a video", "wrong --video suffix"])
def test_an_unreadable_video_or_bad_video_name_is_one_line_and_writes_nothing(
        detector, tmp_path, capsys, case) -> None:
    source = tmp_path / "broken.mp4"
    if case == "not a video":
        source.write_bytes(b"these bytes are no video container")
        extra = []
    else:
        write_mp4(_clip(2), source)
        extra = ["--video", str(tmp_path / "x.avi")]
    with pytest.raises(SystemExit) as stop:
        main(["detect", "predict", "--model", str(detector), str(source),
              "--out", str(tmp_path / "out"), *extra])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ("cannot open the video" in err or ".mp4" in err)
    assert not (tmp_path / "out").exists()
