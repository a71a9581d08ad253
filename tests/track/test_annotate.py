"""``track predict``'s parts: frames in, tracks drawn with ids and trails, video or PNGs out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from roadsight.report.video import write_frames
from roadsight.track.annotate import TrackDrawer, read_frames, track_colour, track_stream
from roadsight.track.runner import build_tracker


def _frames(folder: Path, n: int = 6) -> Path:
    folder.mkdir(parents=True)
    for t in range(n):
        rgb = np.full((60, 120, 3), 90, np.uint8)
        rgb[20:40, 10 + 8 * t:40 + 8 * t] = 230
        Image.fromarray(rgb).save(folder / f"{t:06d}.png")
    return folder


def _detect(rgb: np.ndarray) -> dict[str, np.ndarray]:
    """A perfect detector for the bright box of ``_frames``."""
    ys, xs = np.nonzero(rgb[:, :, 0] > 200)
    return {"boxes": np.asarray([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]], float),
            "scores": np.asarray([0.9]), "labels": np.asarray([1])}


def test_one_object_keeps_one_id_and_leaves_a_trail(tmp_path: Path) -> None:
    frames = list(read_frames(_frames(tmp_path / "in")))
    assert len(frames) == 6 and frames[0].shape == (60, 120, 3)
    drawer = TrackDrawer(trail=4)
    drawn = []
    ids = set()
    for rgb, tracks in track_stream(_detect, frames, build_tracker("bytetrack"), ["Car"]):
        ids.update(tracks.track_id.tolist())
        assert tracks.classes.tolist() == ["Car"]
        drawn.append(drawer(rgb, tracks))
    assert ids == {0}
    assert len(drawer.history[0]) == 4            # trail capped at its length
    colour = np.asarray(track_colour(0))
    assert (np.abs(drawn[-1].reshape(-1, 3) - colour).sum(axis=1) < 5).any()
    assert (frames[-1] == 90).sum() > (drawn[-1] == 90).sum()   # something was drawn


def test_writes_png_frames_and_mp4(tmp_path: Path) -> None:
    frames = list(read_frames(_frames(tmp_path / "in")))
    assert write_frames(frames, tmp_path / "png") == 6
    assert sorted(p.name for p in (tmp_path / "png").iterdir())[0] == "000000.png"
    assert write_frames(frames, tmp_path / "out.mp4") == 6
    again = list(read_frames(tmp_path / "out.mp4"))
    assert len(again) == 6 and again[0].shape == (60, 120, 3)


def _detector_checkpoint(tmp_path: Path) -> Path:
    """An untrained one-class detector, small enough to run on a few frames here."""
    import torch

    from roadsight.core.checkpoint import save_checkpoint
    from roadsight.core.config import config_to_dict
    from roadsight.detect.config import BackboneConfig, DetectConfig, ModelConfig
    from roadsight.detect.model import build_detector

    torch.manual_seed(0)
    model = ModelConfig(backbone=BackboneConfig(name="squeezenet_v1", taps=["fire9"],
                                                weights=None),
                        classes=["Car"], input_size=[128, 64], anchors=[[30.0, 20.0]])
    save_checkpoint(tmp_path / "det.pt", task="detect",
                    config=config_to_dict(DetectConfig(model=model)),
                    model=build_detector(model, weights=None))
    return tmp_path / "det.pt"


def test_predict_command_tracks_a_folder_with_a_detector_checkpoint(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from roadsight.cli.main import main_group

    _detector_checkpoint(tmp_path)
    run = CliRunner().invoke(main_group, ["track", "predict", "--model", str(tmp_path / "det.pt"),
                                          str(_frames(tmp_path / "in", 3)), "--out",
                                          str(tmp_path / "out")])
    assert run.exit_code == 0, run.output
    assert "3 frames tracked" in run.output
    assert len(list((tmp_path / "out").glob("*.png"))) == 3


def test_predict_command_writes_a_gif_file_and_refuses_a_suffix_it_cannot_write(
        tmp_path: Path) -> None:
    from click.testing import CliRunner
    from PIL import Image

    from roadsight.cli.main import main_group

    model, source = _detector_checkpoint(tmp_path), str(_frames(tmp_path / "in", 3))
    run = CliRunner().invoke(main_group, ["track", "predict", "--model", str(model), source,
                                          "--out", str(tmp_path / "x.gif")])
    assert run.exit_code == 0, run.output
    with Image.open(tmp_path / "x.gif") as gif:   # a real GIF, not a folder named x.gif
        assert gif.format == "GIF" and gif.n_frames == 3
    run = CliRunner().invoke(main_group, ["track", "predict", "--model", str(model), source,
                                          "--out", str(tmp_path / "x.avi")])
    assert run.exit_code != 0 and "cannot write .avi files" in str(run.exception)
    assert not (tmp_path / "x.avi").exists()


def test_predict_command_reports_a_corrupt_frame_by_name(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from roadsight.cli.main import main_group
    from roadsight.core.errors import FormatError

    model, source = _detector_checkpoint(tmp_path), _frames(tmp_path / "in", 2)
    (source / "000002.png").write_bytes(b"not a png")
    run = CliRunner().invoke(main_group, ["track", "predict", "--model", str(model),
                                          str(source), "--out", str(tmp_path / "x.mp4")])
    assert isinstance(run.exception, FormatError), run.exception  # was PIL's traceback
    assert run.exception.path == str(source / "000002.png")
    assert not (tmp_path / "x.mp4").exists()
