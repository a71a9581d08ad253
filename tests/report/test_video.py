"""The shared frame writer: mp4 readable back frame for frame, PNG folders, nothing partial."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.report.video import frames_target, write_frames, write_mp4


def _frames(n: int, height: int = 48, width: int = 64) -> list[np.ndarray]:
    """A bright square moving right on grey: each frame differs, so order is checkable."""
    frames = []
    for t in range(n):
        rgb = np.full((height, width, 3), 80, np.uint8)
        rgb[10:30, 4 + 6 * t:24 + 6 * t] = (240, 40, 40)   # red in RGB
        frames.append(rgb)
    return frames


def _decode(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened()
    frames = []
    while (frame := capture.read())[0]:
        frames.append(frame[1][:, :, ::-1])   # BGR -> RGB
    capture.release()
    return frames


def test_mp4_reads_back_with_every_frame_in_order_and_colour(tmp_path: Path) -> None:
    frames = _frames(7)
    assert write_frames(frames, tmp_path / "clip.mp4", fps=10) == 7
    decoded = _decode(tmp_path / "clip.mp4")
    assert len(decoded) == 7 and decoded[0].shape == (48, 64, 3)
    # lossy codec: compare the moving square's position and colour, not exact bytes
    for t, rgb in enumerate(decoded):
        red = (rgb[:, :, 0] > 150) & (rgb[:, :, 1] < 110)
        columns = np.flatnonzero(red.any(axis=0))
        assert abs(columns.min() - (4 + 6 * t)) <= 2 and abs(columns.max() - (23 + 6 * t)) <= 2
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]   # no temporary left


def test_odd_sizes_are_padded_not_cropped(tmp_path: Path) -> None:
    write_mp4(_frames(3, height=35, width=61), tmp_path / "odd.mp4")
    assert _decode(tmp_path / "odd.mp4")[0].shape == (36, 62, 3)


def test_error_midway_leaves_no_file(tmp_path: Path) -> None:
    def failing():
        yield from _frames(3)
        raise OSError("camera unplugged")

    target = tmp_path / "clip.mp4"
    with pytest.raises(OSError, match="unplugged"):
        write_mp4(failing(), target)
    assert list(tmp_path.iterdir()) == []


def test_a_frame_of_another_size_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    frames = _frames(2) + _frames(1, height=50)
    with pytest.raises(RoadsightError, match="same size"):
        write_mp4(frames, tmp_path / "clip.mp4")
    assert list(tmp_path.iterdir()) == []


def test_writer_that_cannot_open_is_a_user_error(tmp_path: Path, monkeypatch) -> None:
    class NoCodec:
        """What OpenCV returns when the codec or the file cannot be opened."""

        def __init__(self, *args) -> None:
            pass

        def isOpened(self) -> bool:
            return False

        def release(self) -> None:
            pass

    with monkeypatch.context() as patch:
        patch.setattr(cv2, "VideoWriter", NoCodec)
        with pytest.raises(RoadsightError, match="cannot open an mp4v video writer"):
            write_mp4(_frames(1), tmp_path / "clip.mp4")
    with pytest.raises(RoadsightError, match="no frames"):
        write_mp4([], tmp_path / "empty.mp4")
    with pytest.raises(RoadsightError, match="uint8 RGB"):
        write_mp4([np.zeros((8, 8), np.float32)], tmp_path / "gray.mp4")
    assert list(tmp_path.iterdir()) == []


def test_png_folder_holds_numbered_lossless_frames(tmp_path: Path) -> None:
    from PIL import Image

    frames = _frames(3)
    assert write_frames(frames, tmp_path / "frames") == 3
    names = sorted(p.name for p in (tmp_path / "frames").iterdir())
    assert names == ["000000.png", "000001.png", "000002.png"]
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "frames/000002.png")),
                                  frames[2])


def test_gif_is_an_animated_file_with_every_frame_in_order(tmp_path: Path) -> None:
    from PIL import Image, ImageSequence

    frames = _frames(4)
    assert write_frames(frames, tmp_path / "clip.GIF", fps=5) == 4
    assert (tmp_path / "clip.GIF").is_file()   # a file, not a folder of PNGs
    with Image.open(tmp_path / "clip.GIF") as gif:
        assert gif.format == "GIF" and gif.n_frames == 4 and gif.info["duration"] == 200
        decoded = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
    for got, want in zip(decoded, frames, strict=True):
        # 256 colours a frame: these three colours survive exactly.
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", ["clip.avi", "clip.MOV", "frame.png", "x.jpg"])
def test_a_suffix_we_cannot_write_is_refused_not_made_a_folder(tmp_path: Path,
                                                               name: str) -> None:
    with pytest.raises(RoadsightError, match=r"cannot write \.\w+ files; name an \.mp4"):
        write_frames(_frames(2), tmp_path / name)
    assert list(tmp_path.iterdir()) == []
    assert [frames_target(n) for n in ("a.mp4", "a.gif", "frames", "run.v2")] == [
        "mp4", "gif", "folder", "folder"]


def test_an_existing_path_of_the_wrong_kind_is_refused_before_writing(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("keep")
    (tmp_path / "old.mp4").mkdir()
    with pytest.raises(RoadsightError, match="is a file; PNG frames need a folder"):
        write_frames(_frames(2), tmp_path / "notes.txt")
    with pytest.raises(RoadsightError, match="is a folder; the mp4 needs a file name"):
        write_frames(_frames(2), tmp_path / "old.mp4")
    assert (tmp_path / "notes.txt").read_text() == "keep"
    assert list((tmp_path / "old.mp4").iterdir()) == []
