"""KITTI object calibration, images, split files and the folder layout."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from roadsight.core.errors import FormatError, RoadsightError
from roadsight.formats.kitti_object import (
    Calib,
    KittiObjectRoot,
    random_split,
    read_calib,
    read_image,
    read_split,
    write_calib,
    write_image,
    write_split,
)

# ------------------------------------------------------------------------ calibration


def test_real_calib_parses_to_the_matrices_of_the_text(shared_data: Path) -> None:
    path = shared_data / "kitti_object" / "training" / "calib" / "000000.txt"
    rows = {line.split(":")[0]: [float(v) for v in line.split(":")[1].split()]
            for line in path.read_text().splitlines() if line.strip()}
    calib = read_calib(path)
    np.testing.assert_array_equal(calib.P2, np.reshape(rows["P2"], (3, 4)))
    np.testing.assert_array_equal(calib.R0_rect, np.reshape(rows["R0_rect"], (3, 3)))
    np.testing.assert_array_equal(calib.Tr_velo_to_cam, np.reshape(rows["Tr_velo_to_cam"], (3, 4)))
    assert calib.P2[0, 0] == 707.0493


def test_real_calibs_write_back_to_the_same_text(shared_data: Path, tmp_path: Path) -> None:
    for path in sorted((shared_data / "kitti_object" / "training" / "calib").glob("*.txt")):
        write_calib(tmp_path / path.name, read_calib(path))
        assert (tmp_path / path.name).read_text().strip() == path.read_text().strip()
        assert read_calib(tmp_path / path.name) == read_calib(path)


def test_calib_round_trips_floats_that_need_more_than_12_digits(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    calib = Calib(*(rng.normal(size=(3, 4)) for _ in range(4)), R0_rect=rng.normal(size=(3, 3)),
                  Tr_velo_to_cam=rng.normal(size=(3, 4)))
    write_calib(tmp_path / "c.txt", calib)
    assert read_calib(tmp_path / "c.txt") == calib
    assert read_calib(tmp_path / "c.txt").Tr_imu_to_velo is None


def _calib_text(shared_data: Path) -> str:
    return (shared_data / "kitti_object" / "training" / "calib" / "000000.txt").read_text()


def _calib_error(tmp_path: Path, text: str) -> FormatError:
    (tmp_path / "c.txt").write_text(text)
    with pytest.raises(FormatError) as caught:
        read_calib(tmp_path / "c.txt")
    return caught.value


def test_calib_with_too_few_numbers_names_the_line(shared_data: Path, tmp_path: Path) -> None:
    lines = _calib_text(shared_data).splitlines()
    lines[2] = lines[2].rsplit(" ", 1)[0]
    error = _calib_error(tmp_path, "\n".join(lines))
    assert error.line == 3
    assert "P2 needs 12 numbers, got 11" in error.why


def test_calib_non_number_names_the_line(shared_data: Path, tmp_path: Path) -> None:
    lines = _calib_text(shared_data).splitlines()
    lines[4] = lines[4].replace("9.999128000000e-01", "x", 1)
    error = _calib_error(tmp_path, "\n".join(lines))
    assert error.line == 5
    assert "not a number: 'x'" in error.why


def test_calib_missing_key_is_an_error(shared_data: Path, tmp_path: Path) -> None:
    lines = [line for line in _calib_text(shared_data).splitlines() if not line.startswith("P2")]
    assert "missing P2" in _calib_error(tmp_path, "\n".join(lines)).why


def test_calib_unknown_or_repeated_key_names_the_line(shared_data: Path, tmp_path: Path) -> None:
    lines = _calib_text(shared_data).splitlines()
    assert _calib_error(tmp_path, "\n".join([*lines[:6], "P4: 1 2 3"])).line == 7
    assert "P1 given twice" in _calib_error(tmp_path, "\n".join([*lines, lines[1]])).why


# ------------------------------------------------------------------------ images


def test_real_images_decode_to_rgb_uint8_of_their_size(shared_data: Path) -> None:
    for path in sorted((shared_data / "kitti_object" / "training" / "image_2").glob("*.png"))[:3]:
        pixels = read_image(path)
        with Image.open(path) as image:
            assert pixels.shape == (image.height, image.width, 3)
        assert pixels.dtype == np.uint8


def test_image_round_trips_exactly(tmp_path: Path) -> None:
    pixels = np.random.default_rng(2).integers(0, 256, (7, 11, 3), dtype=np.uint8)
    write_image(tmp_path / "a.png", pixels)
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), pixels)


@pytest.mark.parametrize("mode", ["L", "RGBA", "P"])
def test_other_modes_become_rgb(tmp_path: Path, mode: str) -> None:
    Image.new(mode, (5, 4), 200).save(tmp_path / "m.png")
    pixels = read_image(tmp_path / "m.png")
    assert pixels.shape == (4, 5, 3)
    assert pixels.dtype == np.uint8


def test_truncated_png_is_a_format_error(tmp_path: Path) -> None:
    buffer = io.BytesIO()
    Image.fromarray(np.full((40, 40, 3), 9, np.uint8)).save(buffer, format="PNG")
    (tmp_path / "t.png").write_bytes(buffer.getvalue()[: len(buffer.getvalue()) // 2])
    with pytest.raises(FormatError, match="not a readable image"):
        read_image(tmp_path / "t.png")


@pytest.mark.parametrize("content", [b"", b"Car 0 0 0\n", b"\x89PNG\r\n\x1a\n"])
def test_empty_or_non_image_file_is_a_format_error(tmp_path: Path, content: bytes) -> None:
    (tmp_path / "x.png").write_bytes(content)
    with pytest.raises(FormatError) as caught:
        read_image(tmp_path / "x.png")
    assert caught.value.path == str(tmp_path / "x.png")


def test_missing_image_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such file"):
        read_image(tmp_path / "absent.png")


def test_write_image_refuses_wrong_arrays(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="uint8"):
        write_image(tmp_path / "f.png", np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="H x W x 3"):
        write_image(tmp_path / "g.png", np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="PNG"):
        write_image(tmp_path / "h.jpg", np.zeros((4, 4, 3), np.uint8))


# ------------------------------------------------------------------------ splits and layout


def test_split_file_round_trips(tmp_path: Path) -> None:
    write_split(tmp_path / "val.txt", ["000003", "000001", "000010"])
    assert (tmp_path / "val.txt").read_text() == "000003\n000001\n000010\n"
    assert read_split(tmp_path / "val.txt") == ["000003", "000001", "000010"]


def test_split_file_with_a_repeated_id_names_the_line(tmp_path: Path) -> None:
    (tmp_path / "s.txt").write_text("000001\n000002\n\n000001\n")
    with pytest.raises(FormatError) as caught:
        read_split(tmp_path / "s.txt")
    assert caught.value.line == 4
    assert "already listed on line 1" in caught.value.why


def test_split_file_with_two_ids_on_a_line_names_the_line(tmp_path: Path) -> None:
    (tmp_path / "s.txt").write_text("000001\n000002 000003\n")
    with pytest.raises(FormatError) as caught:
        read_split(tmp_path / "s.txt")
    assert caught.value.line == 2


def test_random_split_is_reproducible_and_independent_of_input_order() -> None:
    ids = [f"{i:06d}" for i in range(100)]
    train, val = random_split(ids, 0.3, seed=7)
    assert (train, val) == random_split(list(reversed(ids)), 0.3, seed=7)
    assert len(val) == 30
    assert sorted(train + val) == ids
    assert random_split(ids, 0.3, seed=8)[1] != val


@pytest.mark.parametrize("fraction", [0.0, 1.0, -0.1, 0.01])
def test_random_split_refuses_an_empty_side(fraction: float) -> None:
    with pytest.raises(RoadsightError):
        random_split([f"{i:06d}" for i in range(20)], fraction, seed=0)


def test_root_accepts_the_parent_or_the_training_folder(shared_data: Path) -> None:
    parent = KittiObjectRoot(shared_data / "kitti_object")
    training = KittiObjectRoot(shared_data / "kitti_object" / "training")
    assert parent.image_dir == training.image_dir == shared_data / "kitti_object/training/image_2"
    assert parent.frame_ids() == training.frame_ids() == [f"{i:06d}" for i in range(20)]
    assert parent.label_path("000004").read_text().startswith("Car 0.00 0 1.96")
    assert parent.calib_path("000004").is_file()
    assert parent.image_path("000004").is_file()
    assert parent.split_path("val") == shared_data / "kitti_object" / "ImageSets" / "val.txt"


def test_root_without_images_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RoadsightError, match="no image_2"):
        KittiObjectRoot(tmp_path).frame_ids()
    with pytest.raises(RoadsightError, match="no such folder"):
        KittiObjectRoot(tmp_path / "absent")
