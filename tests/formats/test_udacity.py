"""Udacity driving logs: every layout seen in the wild reads to the same numbers and paths."""

from __future__ import annotations

import subprocess
import sys
import warnings
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadsight.core.errors import FormatError
from roadsight.formats.udacity import (
    REAL_STEERING_UNIT,
    DrivingLogRow,
    read_camera_image,
    read_driving_log,
    read_interpolated,
    read_steering_log,
    recording_ids,
    timestamp_from_name,
    udacity_image_name,
    write_driving_log,
)

START = datetime(2016, 12, 1, 13, 30, 48, 287000)


def make_images(folder: Path, times: list[datetime]) -> list[tuple[str, str, str]]:
    """Empty files are enough: the reader checks existence, not pixels."""
    img = folder / "IMG"
    img.mkdir(parents=True, exist_ok=True)
    names = []
    for when in times:
        triple = tuple(udacity_image_name(cam, when) for cam in ("center", "left", "right"))
        for name in triple:
            (img / name).touch()
        names.append(triple)
    return names


def frames(n: int, step_s: float = 0.1, start: datetime = START) -> list[datetime]:
    return [start + timedelta(seconds=i * step_s) for i in range(n)]


def test_real_lake_recording_loads_with_bare_file_names(shared_data: Path) -> None:
    log = read_driving_log(shared_data / "udacity_sim/lake/driving_log.csv")
    assert len(log) == 3365
    assert log.skipped == 0
    assert all(Path(p).is_file() for p in log.center[:: 500] + log.left[:: 500])
    assert Path(log.center[0]).parent.name == "IMG"
    assert log.steering.min() >= -1 and log.steering.max() <= 1
    assert log.recordings() == [slice(0, 3365)]
    image = read_camera_image(log.center[0])
    assert image.shape == (160, 320, 3) and image.dtype == np.uint8


def test_header_and_comma_space_layouts_read_the_same(tmp_path: Path) -> None:
    names = make_images(tmp_path, frames(3))
    plain = "\n".join(f"IMG/{c},IMG/{lf},IMG/{r},{i / 10},0.5,0,20.1" for i, (c, lf, r)
                      in enumerate(names))
    spaced = "center,left,right,steering,throttle,brake,speed\n" + "\n".join(
        f"IMG/{c}, IMG/{lf}, IMG/{r}, {i / 10}, 0.5, 0, 20.1" for i, (c, lf, r)
        in enumerate(names))
    (tmp_path / "a.csv").write_text(plain)
    (tmp_path / "b.csv").write_text(spaced)
    a, b = read_driving_log(tmp_path / "a.csv"), read_driving_log(tmp_path / "b.csv")
    assert a.center == b.center and a.right == b.right
    np.testing.assert_array_equal(a.steering, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(a.steering, b.steering)
    assert b.line.tolist() == [2, 3, 4]


def test_windows_paths_with_spaces_fall_back_to_img_folder_by_name(tmp_path: Path) -> None:
    (c, lf, r), = make_images(tmp_path, frames(1))
    base = r"C:\Users\Some One\Desktop\my data\IMG" + "\\"
    (tmp_path / "log.csv").write_text(f"{base}{c},{base}{lf},{base}{r},-0.25,1,0,30\n")
    log = read_driving_log(tmp_path / "log.csv")
    assert log.center == (str(tmp_path / "IMG" / c),)
    assert log.steering[0] == -0.25


def test_absolute_posix_paths_and_images_beside_the_csv(tmp_path: Path) -> None:
    times = frames(2)
    (c0, l0, r0), _ = make_images(tmp_path / "elsewhere", times)
    beside = [udacity_image_name(cam, times[1]) for cam in ("center", "left", "right")]
    for name in beside:
        (tmp_path / name).touch()
    absolute = tmp_path / "elsewhere" / "IMG"
    text = (f"{absolute / c0},{absolute / l0},{absolute / r0},0,0,0,0\n"
            f"/gone/{beside[0]},/gone/{beside[1]},/gone/{beside[2]},0,0,0,0\n")
    (tmp_path / "log.csv").write_text(text)
    log = read_driving_log(tmp_path / "log.csv")
    assert log.center == (str(absolute / c0), str(tmp_path / beside[0]))


def test_scientific_notation_and_extra_columns_warn(tmp_path: Path) -> None:
    (c, lf, r), = make_images(tmp_path, frames(1))
    (tmp_path / "log.csv").write_text(f"IMG/{c},IMG/{lf},IMG/{r},-1.5E-02,9.8e-1,0,3.0e1,x,y\n")
    with pytest.warns(UserWarning, match="extra trailing columns"):
        log = read_driving_log(tmp_path / "log.csv")
    assert log.steering[0] == -0.015 and log.throttle[0] == 0.98 and log.speed[0] == 30.0


def test_missing_image_is_an_error_naming_the_line_unless_skipped(tmp_path: Path) -> None:
    names = make_images(tmp_path, frames(3))
    (tmp_path / "IMG" / names[1][2]).unlink()  # right camera of the second row
    text = "".join(f"IMG/{c},IMG/{lf},IMG/{r},0,0,0,0\n" for c, lf, r in names)
    (tmp_path / "log.csv").write_text(text)
    with pytest.raises(FormatError, match=r"log\.csv:2: right image not found") as caught:
        read_driving_log(tmp_path / "log.csv")
    assert caught.value.line == 2
    log = read_driving_log(tmp_path / "log.csv", skip_missing=True)
    assert len(log) == 2 and log.skipped == 1 and log.line.tolist() == [1, 3]


def test_a_log_whose_every_row_is_skipped_is_an_error_not_an_empty_log(tmp_path: Path) -> None:
    names = make_images(tmp_path, frames(2))
    text = "".join(f"IMG/{c},IMG/{lf},IMG/{r},0,0,0,0\n" for c, lf, r in names)
    (tmp_path / "log.csv").write_text(text)
    for triple in names:
        (tmp_path / "IMG" / triple[0]).unlink()
    with pytest.raises(FormatError, match="all 2 rows were skipped") as caught:
        read_driving_log(tmp_path / "log.csv", skip_missing=True)
    assert str(caught.value).startswith(str(tmp_path / "log.csv"))


def test_empty_logs_are_refused_by_reader_and_writer(tmp_path: Path) -> None:
    (tmp_path / "log.csv").write_text("center,left,right,steering,throttle,brake,speed\n")
    with pytest.raises(FormatError, match="no rows"):
        read_driving_log(tmp_path / "log.csv")
    with pytest.raises(ValueError, match="without rows"):
        write_driving_log(tmp_path / "out.csv", [])
    assert not (tmp_path / "out.csv").exists()
    header = "index,timestamp,width,height,frame_id,filename,angle,torque,speed,lat,long,alt\n"
    (tmp_path / "interpolated.csv").write_text(header)
    with pytest.raises(FormatError, match="no center_camera rows"):
        read_interpolated(tmp_path / "interpolated.csv")
    t = 1479425441182877835
    (tmp_path / "interpolated.csv").write_text(
        header + f"0,{t},640,480,center_camera,center/{t}.jpg,0,0,1,0,0,0\n")
    with pytest.raises(FormatError, match="all 1 rows were skipped"):
        read_interpolated(tmp_path / "interpolated.csv", skip_missing=True)


@pytest.mark.parametrize(("row", "why"), [
    ("IMG/{c},IMG/{l},IMG/{r},zero,0,0,0", "steering is not a number"),
    ("IMG/{c},IMG/{l},IMG/{r},0,0,0", "expected 7 columns"),
    ("IMG/{c},IMG/{l},IMG/{r},0,nan,0,0", "throttle is not finite"),
    (",IMG/{l},IMG/{r},0,0,0,0", "empty center image path"),
])
def test_bad_rows_raise_format_error_with_line(tmp_path: Path, row: str, why: str) -> None:
    (c, lf, r), = make_images(tmp_path, frames(1))
    good = f"IMG/{c},IMG/{lf},IMG/{r},0,0,0,0"
    (tmp_path / "log.csv").write_text(good + "\n\n" + row.format(c=c, l=lf, r=r) + "\n")
    with pytest.raises(FormatError, match=why) as caught:
        read_driving_log(tmp_path / "log.csv")
    assert caught.value.line == 3


def test_recordings_split_where_file_name_time_jumps_over_one_second(tmp_path: Path) -> None:
    times = frames(3) + frames(2, start=START + timedelta(seconds=1.2)) \
        + frames(2, start=START + timedelta(minutes=5))
    rows = [DrivingLogRow(f"IMG/{c}", f"IMG/{lf}", f"IMG/{r}", 0.0, 0.0, 0.0, 0.0)
            for c, lf, r in make_images(tmp_path, times)]
    write_driving_log(tmp_path / "log.csv", rows)
    log = read_driving_log(tmp_path / "log.csv")
    # 0.0, 0.1, 0.2 | 1.2 (gap 1.0 s: same recording), 1.3 | +5 min
    assert log.recording.tolist() == [0, 0, 0, 0, 0, 1, 1]
    assert log.recordings() == [slice(0, 5), slice(5, 7)]
    tail = log[4:]
    assert tail.recording.tolist() == [0, 1, 1] and len(tail) == 3


def test_recording_ids_on_gaps_backward_jumps_and_unknown_times() -> None:
    stamps = np.array([0.0, 0.5, 2.0, np.nan, 2.1, 1.0, 1.05])
    assert recording_ids(stamps).tolist() == [0, 0, 1, 1, 1, 2, 2]


def test_timestamp_from_windows_name() -> None:
    name = r"C:\sim\IMG\center_2016_12_01_13_30_48_287.jpg"
    later = "center_2016_12_01_13_30_49_387.jpg"
    assert timestamp_from_name(later) - timestamp_from_name(name) == pytest.approx(1.1)
    assert np.isnan(timestamp_from_name("frame_0001.jpg"))
    assert np.isnan(timestamp_from_name("center_2016_13_41_13_30_48_287.jpg"))


def test_write_then_read_round_trips_numbers_exactly(tmp_path: Path) -> None:
    names = make_images(tmp_path, frames(4))
    values = [(-0.1234567890123, 1e-17, 0.0, 29.999999999), (1.0, 0.3, 0.7, 0.1),
              (-1.0, 0.0, 1.0, 5e-300), (0.1 + 0.2, 2 / 3, 0.0, 1 / 7)]
    rows = [DrivingLogRow(f"IMG/{c}", f"IMG/{lf}", f"IMG/{r}", *v)
            for (c, lf, r), v in zip(names, values, strict=True)]
    for header in (False, True):
        write_driving_log(tmp_path / "log.csv", rows, header=header)
        log = read_driving_log(tmp_path / "log.csv")
        back = [(row.steering, row.throttle, row.brake, row.speed) for row in log.rows()]
        assert back == values
        assert [Path(row.center).name for row in log.rows()] == [n[0] for n in names]
    assert (tmp_path / "log.csv").read_text().startswith("center,left,right,steering,")


def test_interpolated_csv_keeps_one_camera_angle_in_radians(tmp_path: Path) -> None:
    (tmp_path / "center").mkdir()
    (tmp_path / "left").mkdir()
    lines = ["index,timestamp,width,height,frame_id,filename,angle,torque,speed,lat,long,alt"]
    t0 = 1479425441182877835
    for i in range(4):
        t = t0 + i * 50_000_000 + (5_000_000_000 if i >= 2 else 0)
        for cam in ("left", "center"):
            name = f"{cam}/{t}.jpg"
            (tmp_path / name).touch()
            lines.append(f"{i},{t},640,480,{cam}_camera,{name},{0.01 * i},0.1,12.5,37.4,-122.1,-5")
    (tmp_path / "interpolated.csv").write_text("\n".join(lines) + "\n")
    log = read_steering_log(tmp_path)
    assert len(log) == 4 and log.left is None and not log.has_throttle
    assert all("/center/" in p for p in log.center)
    np.testing.assert_allclose(log.steering, [0.0, 0.01, 0.02, 0.03])
    assert log.recording.tolist() == [0, 0, 1, 1]
    assert np.isnan(log.throttle).all() and log.steering_unit == REAL_STEERING_UNIT
    left = read_interpolated(tmp_path / "interpolated.csv", camera="left_camera")
    assert all("/left/" in p for p in left.center)


def test_formats_module_does_not_import_torch() -> None:
    code = "import sys, roadsight.formats.udacity; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


FIELD = st.one_of(
    st.sampled_from(["IMG/center_2016_12_01_13_30_48_287.jpg", "0", "-1e-3", "nan", "inf", "",
                     " ", "1,5", '"', "C:\\a b\\IMG\\left_2016_12_01_13_30_48_287.jpg",
                     "center", "\x00", "1e999"]),
    st.text(max_size=12),
)
LINE = st.lists(FIELD, min_size=0, max_size=9).map(",".join)


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(LINE, max_size=6), raw=st.binary(max_size=40), use_raw=st.booleans())
def test_fuzzed_logs_raise_only_format_error(tmp_path: Path, lines: list[str], raw: bytes,
                                             use_raw: bool) -> None:
    make_images(tmp_path, [START])
    target = tmp_path / "fuzz.csv"
    if use_raw:
        target.write_bytes(raw)
    else:
        target.write_text("\n".join(lines), encoding="utf-8", errors="surrogatepass")
    for skip in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                log = read_driving_log(target, skip_missing=skip)
            except FormatError:
                continue
        assert len(log.center) == len(log.steering) == len(log.recording)
        assert np.isfinite(log.steering).all()
