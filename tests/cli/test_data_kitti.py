"""``roadsight data split`` and ``roadsight data check`` on the real sample and broken copies."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from roadsight.cli.main import main, main_group


@pytest.fixture
def sample_copy(shared_data: Path, tmp_path: Path) -> Path:
    """A writable copy of the 20 real frames (images linked, text files copied)."""
    source = shared_data / "kitti_object" / "training"
    root = tmp_path / "kitti"
    for folder in ("label_2", "calib"):
        shutil.copytree(source / folder, root / "training" / folder)
    (root / "training" / "image_2").mkdir()
    for image in sorted((source / "image_2").glob("*.png")):
        (root / "training" / "image_2" / image.name).symlink_to(image)
    for path in (root / "training").rglob("*.txt"):
        path.chmod(0o644)
    return root


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    out, err = capsys.readouterr()
    return int(stop.value.code or 0), out, err


def _count_from_text(label_dir: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for path in label_dir.glob("*.txt"):
        for line in path.read_text().splitlines():
            if line.strip():
                counts[line.split()[0]] = counts.get(line.split()[0], 0) + 1
    return counts


def test_split_writes_a_reproducible_70_30_split(sample_copy: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["data", "split", "--root", str(sample_copy), "--seed", "4"], capsys)
    assert code == 0
    assert "train: 14 frames" in out and "val: 6 frames" in out
    train = (sample_copy / "ImageSets" / "train.txt").read_text().split()
    val = (sample_copy / "ImageSets" / "val.txt").read_text().split()
    assert sorted(train + val) == [f"{i:06d}" for i in range(20)]
    _run(["data", "split", "--root", str(sample_copy), "--seed", "4"], capsys)
    assert (sample_copy / "ImageSets" / "val.txt").read_text().split() == val
    _run(["data", "split", "--root", str(sample_copy), "--seed", "5"], capsys)
    assert (sample_copy / "ImageSets" / "val.txt").read_text().split() != val


def test_split_with_a_bad_fraction_exits_2(sample_copy: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["data", "split", "--root", str(sample_copy), "--val-fraction", "1.5"],
                        capsys)
    assert code == 2
    assert "--val-fraction" in err


def test_check_prints_the_counts_of_the_real_sample(shared_data: Path) -> None:
    root = shared_data / "kitti_object"
    result = CliRunner().invoke(main_group, ["data", "check", "--root", str(root)])
    assert result.exit_code == 0, result.output
    counts = _count_from_text(root / "training" / "label_2")
    assert f"frames: 20  objects: {sum(counts.values())}" in result.output
    for kind, n in counts.items():
        assert re.search(rf"^{kind}\s+{n}\s", result.output, re.M), kind
    assert "Car 12/22/25" in result.output
    assert "1242x375 x17" in result.output


def test_check_json_holds_the_statistics(sample_copy: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    _run(["data", "split", "--root", str(sample_copy), "--seed", "1"], capsys)
    split = sample_copy / "ImageSets" / "val.txt"
    out_json = tmp_path / "stats.json"
    code, _, _ = _run(["data", "check", "--root", str(sample_copy), "--split", str(split),
                       "--json", str(out_json)], capsys)
    assert code == 0
    stats = json.loads(out_json.read_text())
    assert stats["frames"] == 6
    label_dir = sample_copy / "training" / "label_2"
    expected = sum(1 for fid in split.read_text().split()
                   for line in (label_dir / f"{fid}.txt").read_text().splitlines() if line.strip())
    assert sum(stats["objects"].values()) == expected


def test_check_stops_at_a_corrupted_label_with_path_and_line(
        sample_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    label = sample_copy / "training" / "label_2" / "000006.txt"
    lines = label.read_text().splitlines()
    lines[2] = lines[2].replace("Car", "Kar", 1)
    label.write_text("\n".join(lines) + "\n")
    code, _, err = _run(["data", "check", "--root", str(sample_copy)], capsys)
    assert code == 2
    assert f"{label}:3: unknown object type 'Kar'" in err
    assert "Traceback" not in err


def test_check_stops_at_a_missing_image(sample_copy: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    (sample_copy / "training" / "image_2" / "000011.png").unlink()
    code, _, err = _run(["data", "check", "--root", str(sample_copy)], capsys)
    assert code == 2
    assert "000011.txt: no image 000011.png" in err


def test_check_stops_at_a_truncated_image(sample_copy: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    image = sample_copy / "training" / "image_2" / "000002.png"
    data = image.read_bytes()
    image.unlink()
    image.write_bytes(data[: len(data) // 3])
    code, _, err = _run(["data", "check", "--root", str(sample_copy)], capsys)
    assert code == 2
    assert f"{image}: not a readable image" in err


def test_check_stops_at_a_bad_calib_line(sample_copy: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    calib = sample_copy / "training" / "calib" / "000013.txt"
    calib.write_text(calib.read_text().replace("R0_rect: ", "R0_rect: 1 "))
    code, _, err = _run(["data", "check", "--root", str(sample_copy)], capsys)
    assert code == 2
    assert f"{calib}:5: R0_rect needs 9 numbers, got 10" in err


def test_commands_explain_their_options() -> None:
    for command in ("split", "check"):
        result = CliRunner().invoke(main_group, ["data", command, "--help"])
        assert result.exit_code == 0
        assert "--root" in result.output and "KITTI object root" in result.output
