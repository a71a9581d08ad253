"""KITTI object label and result files: reading, validation with line numbers, round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import (
    OBJECT_TYPES,
    ObjectLabels,
    read_labels,
    read_labels_many,
    read_labels_stacked,
    read_results,
    read_results_many,
    write_labels,
    write_results,
)

CAR = "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57"
DONTCARE = "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10"
DETECTION = "Car -1 -1 -10 387.63 181.54 423.81 203.12 -1 -1 -1 -1000 -1000 -1000 -10 0.93"


def _write(tmp_path: Path, text: str | bytes, name: str = "000000.txt") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def _label_error(tmp_path: Path, text: str) -> FormatError:
    with pytest.raises(FormatError) as caught:
        read_labels(_write(tmp_path, text))
    return caught.value


def _result_error(tmp_path: Path, text: str) -> FormatError:
    with pytest.raises(FormatError) as caught:
        read_results(_write(tmp_path, text))
    return caught.value


def _replace_field(row: str, index: int, value: str) -> str:
    fields = row.split()
    fields[index] = value
    return " ".join(fields)


# ------------------------------------------------------------------------ real KITTI files


def test_real_labels_parse_with_the_numbers_of_the_text(shared_data: Path) -> None:
    label_dir = shared_data / "kitti_object" / "training" / "label_2"
    paths = sorted(label_dir.glob("*.txt"))
    assert len(paths) == 20
    for path in paths:
        rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
        labels = read_labels(path)
        assert len(labels) == len(rows)
        assert labels.type.tolist() == [row[0] for row in rows]
        assert labels.occluded.tolist() == [int(row[2]) for row in rows]
        expected_boxes = np.array([[float(v) for v in row[4:8]] for row in rows]).reshape(-1, 4)
        np.testing.assert_array_equal(labels.bbox, expected_boxes)
        np.testing.assert_array_equal(labels.location[:, 2], [float(row[13]) for row in rows])
        assert labels.score is None


def test_real_labels_round_trip_exactly(shared_data: Path, tmp_path: Path) -> None:
    for path in sorted((shared_data / "kitti_object" / "training" / "label_2").glob("*.txt")):
        original = read_labels(path)
        write_labels(tmp_path / path.name, original)
        assert read_labels(tmp_path / path.name) == original


def test_real_labels_are_written_with_kittis_two_decimals(shared_data: Path,
                                                          tmp_path: Path) -> None:
    path = shared_data / "kitti_object" / "training" / "label_2" / "000000.txt"
    write_labels(tmp_path / "out.txt", read_labels(path))
    assert (tmp_path / "out.txt").read_text() == path.read_text()


def test_golden_detection_files_parse_as_results(shared_data: Path) -> None:
    det_dir = shared_data / "kitti_object" / "devkit_golden" / "labels_as_detections" / "det"
    paths = sorted(det_dir.glob("*.txt"))
    results = read_results_many(paths)
    assert [len(r) for r in results] == [
        sum(1 for line in p.read_text().splitlines() if line.strip()) for p in paths]
    assert all(r.score is not None and np.all(r.score == 1.0) for r in results)


# ------------------------------------------------------------------------ structure


def test_empty_file_is_a_frame_without_objects(tmp_path: Path) -> None:
    labels = read_labels(_write(tmp_path, ""))
    assert len(labels) == 0
    assert labels.bbox.shape == (0, 4)
    assert read_results(_write(tmp_path, "")).score.shape == (0,)


def test_blank_trailing_lines_are_ignored(tmp_path: Path) -> None:
    labels = read_labels(_write(tmp_path, f"{CAR}\n{DONTCARE}\n\n   \n"))
    assert labels.type.tolist() == ["Car", "DontCare"]


def test_crlf_line_endings_read_like_lf(tmp_path: Path) -> None:
    crlf = read_labels(_write(tmp_path, f"{CAR}\r\n{DONTCARE}\r\n", "a.txt"))
    lf = read_labels(_write(tmp_path, f"{CAR}\n{DONTCARE}\n", "b.txt"))
    assert crlf == lf


def test_dontcare_placeholders_are_valid_ground_truth(tmp_path: Path) -> None:
    labels = read_labels(_write(tmp_path, DONTCARE + "\n"))
    assert labels.truncated.tolist() == [-1.0]
    assert labels.occluded.tolist() == [-1]
    np.testing.assert_array_equal(labels.location, [[-1000.0, -1000.0, -1000.0]])


def test_result_placeholders_are_valid(tmp_path: Path) -> None:
    results = read_results(_write(tmp_path, DETECTION + "\n"))
    assert results.score.tolist() == [0.93]
    assert results.occluded.tolist() == [-1]


def test_type_names_compare_case_insensitively_and_come_back_in_kitti_spelling(
        tmp_path: Path) -> None:
    text = "car" + DETECTION[3:] + "\n" + "PERSON_SITTING" + DETECTION[3:] + "\n"
    assert read_results(_write(tmp_path, text)).type.tolist() == ["Car", "Person_sitting"]


def test_columns_have_the_documented_dtypes_and_shapes(tmp_path: Path) -> None:
    labels = read_labels(_write(tmp_path, f"{CAR}\n{DONTCARE}\n"))
    assert labels.type.dtype == np.dtype("<U14")
    assert labels.occluded.dtype == np.int64
    for column, shape in ((labels.truncated, (2,)), (labels.alpha, (2,)), (labels.bbox, (2, 4)),
                          (labels.dimensions, (2, 3)), (labels.location, (2, 3)),
                          (labels.rotation_y, (2,))):
        assert column.dtype == np.float64
        assert column.shape == shape
    np.testing.assert_array_equal(labels.dimensions[0], [1.67, 1.87, 3.69])
    assert labels.rotation_y[0] == 1.57


# ------------------------------------------------------------------------ validation rules


def test_wrong_field_count_names_the_line(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{DONTCARE}\n{CAR.rsplit(' ', 1)[0]}\n")
    assert error.line == 3
    assert "14 fields, expected 15" in str(error)
    assert str(error).startswith(f"{tmp_path / '000000.txt'}:3: ")


def test_extra_field_in_a_label_file_is_an_error(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR} 0.5\n")
    assert error.line == 1
    assert "16 fields, expected 15" in error.why


def test_non_number_names_the_line_and_field(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{_replace_field(CAR, 5, '18l.54')}\n")
    assert error.line == 2
    assert "field 6 (y1) is not a number: '18l.54'" in error.why


def test_nan_is_not_a_number(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{_replace_field(CAR, 3, 'nan')}\n")
    assert error.line == 1
    assert "field 4 (alpha) is not a number" in error.why


def test_overflowing_number_is_out_of_range(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{CAR}\n{_replace_field(CAR, 13, '1e999')}\n")
    assert error.line == 3
    assert "field 14 (z) is out of range" in error.why


def test_unknown_type_names_the_line(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{_replace_field(CAR, 0, 'Bus')}\n")
    assert error.line == 2
    assert "unknown object type 'Bus'" in error.why


def test_x2_below_x1_names_the_line(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{_replace_field(CAR, 6, '300.00')}\n")
    assert error.line == 1
    assert "x2 < x1" in error.why


def test_y2_below_y1_names_the_line(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{_replace_field(CAR, 7, '100.00')}\n")
    assert error.line == 2
    assert "y2 < y1" in error.why


def test_zero_size_box_is_valid(tmp_path: Path) -> None:
    row = _replace_field(_replace_field(CAR, 6, "387.63"), 7, "181.54")
    assert len(read_labels(_write(tmp_path, row + "\n"))) == 1


def test_occlusion_outside_0_to_3_names_the_line(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{DONTCARE}\n{_replace_field(CAR, 2, '4')}\n")
    assert error.line == 2
    assert "occluded must be 0, 1, 2 or 3, got 4" in error.why


def test_negative_occlusion_on_a_car_is_an_error(tmp_path: Path) -> None:
    assert _label_error(tmp_path, f"{_replace_field(CAR, 2, '-1')}\n").line == 1


def test_fractional_occlusion_is_an_error_even_for_dontcare(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{_replace_field(DONTCARE, 2, '0.5')}\n")
    assert error.line == 2
    assert "occluded must be an integer" in error.why


def test_truncation_above_one_names_the_line(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{CAR}\n{_replace_field(CAR, 1, '1.01')}\n")
    assert error.line == 3
    assert "truncated must lie in [0, 1], got 1.01" in error.why


def test_negative_truncation_on_a_car_is_an_error(tmp_path: Path) -> None:
    assert _label_error(tmp_path, f"{_replace_field(CAR, 1, '-1')}\n").line == 1


def test_line_numbers_count_blank_lines(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"\n{CAR}\n\n{_replace_field(CAR, 0, 'Bus')}\n")
    assert error.line == 4


def test_result_row_without_score_names_the_line(tmp_path: Path) -> None:
    error = _result_error(tmp_path, f"{DETECTION}\n{DETECTION.rsplit(' ', 1)[0]}\n")
    assert error.line == 2
    assert "15 fields, expected 16 (the score is missing)" in error.why


def test_result_score_must_be_a_number(tmp_path: Path) -> None:
    error = _result_error(tmp_path, f"{_replace_field(DETECTION, 15, 'high')}\n")
    assert error.line == 1
    assert "field 16 (score) is not a number" in error.why


def test_result_box_is_validated(tmp_path: Path) -> None:
    error = _result_error(tmp_path, f"{DETECTION}\n{_replace_field(DETECTION, 7, '1.0')}\n")
    assert error.line == 2
    assert "y2 < y1" in error.why


def test_result_type_is_validated(tmp_path: Path) -> None:
    assert "unknown object type" in _result_error(tmp_path,
                                                  _replace_field(DETECTION, 0, "Auto")).why


def test_result_rows_may_hold_out_of_range_truncation_and_occlusion(tmp_path: Path) -> None:
    row = _replace_field(_replace_field(DETECTION, 1, "7.5"), 2, "9")
    assert read_results(_write(tmp_path, row)).occluded.tolist() == [9]


def test_control_characters_inside_a_field_are_an_error(tmp_path: Path) -> None:
    error = _label_error(tmp_path, f"{CAR}\n{CAR.replace(' ', chr(0x0C), 1)}\n")
    assert error.line == 2


def test_non_utf8_bytes_name_the_line(tmp_path: Path) -> None:
    with pytest.raises(FormatError) as caught:
        read_labels(_write(tmp_path, f"{CAR}\n{CAR}\n".encode() + b"Car \xff\n"))
    assert caught.value.line == 3
    assert "UTF-8" in caught.value.why


def test_missing_file_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such file"):
        read_labels(tmp_path / "absent.txt")


def test_batch_read_reports_the_first_bad_file_in_order(tmp_path: Path) -> None:
    paths = [_write(tmp_path, f"{CAR}\n", "a.txt"),
             _write(tmp_path, f"{CAR}\n{_replace_field(CAR, 0, 'Bus')}\n", "b.txt"),
             _write(tmp_path, "Car 1\n", "c.txt")]
    with pytest.raises(FormatError) as caught:
        read_labels_many(paths)
    assert (caught.value.path, caught.value.line) == (str(paths[1]), 2)


# ------------------------------------------------------------------------ batches and writing


def test_batch_read_equals_file_by_file(shared_data: Path, tmp_path: Path) -> None:
    paths = sorted((shared_data / "kitti_object" / "training" / "label_2").glob("*.txt"))
    # An empty file and one with a blank line inside go through the exact parser: the
    # frames must still line up with their paths.
    paths.insert(3, _write(tmp_path, "", "empty.txt"))
    paths.insert(7, _write(tmp_path, f"{CAR}\n\n{DONTCARE}\n", "gap.txt"))
    many = read_labels_many(paths)
    assert [m == read_labels(p) for m, p in zip(many, paths, strict=True)] == [True] * len(paths)
    stacked = read_labels_stacked(paths)
    assert stacked.offsets.tolist() == np.cumsum([0] + [len(m) for m in many]).tolist()
    assert stacked.labels == ObjectLabels.concat(many)
    assert stacked.frame_of_row().tolist() == [i for i, m in enumerate(many) for _ in range(len(m))]


def test_results_round_trip_exactly_with_any_floats(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    n = 50
    x1 = rng.uniform(-50, 1200, n)
    y1 = rng.uniform(-50, 370, n)
    values = np.column_stack([rng.uniform(0, 1, n), rng.integers(-1, 4, n), rng.normal(0, 2, n),
                              x1, y1, x1 + rng.exponential(50, n), y1 + rng.exponential(30, n),
                              rng.normal(0, 1e6, (n, 3)), rng.normal(0, 1e-9, (n, 3)),
                              rng.normal(0, 1, n), rng.uniform(0, 1, n)])
    rows = [(OBJECT_TYPES[i % 9], *v) for i, v in enumerate(values.tolist())]
    results = ObjectLabels.from_rows(rows, with_score=True)
    write_results(tmp_path / "r.txt", results)
    assert read_results(tmp_path / "r.txt") == results


def test_labels_with_score_write_as_15_field_labels(tmp_path: Path) -> None:
    results = read_results(_write(tmp_path, "Car 0 0 1 1 2 3 4 1 1 1 1 1 1 1 0.5\n"))
    write_labels(tmp_path / "l.txt", results)
    assert len((tmp_path / "l.txt").read_text().split()) == 15


def test_writing_results_without_score_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="score"):
        write_results(tmp_path / "r.txt", read_labels(_write(tmp_path, CAR)))


def test_writing_a_row_that_would_not_read_back_is_refused(tmp_path: Path) -> None:
    labels = read_labels(_write(tmp_path, f"{CAR}\n{CAR}\n"))
    labels.bbox[1, 2] = 0.0  # x2 < x1
    with pytest.raises(ValueError, match="row 1 would not read back: x2 < x1"):
        write_labels(tmp_path / "bad.txt", labels)
    assert not (tmp_path / "bad.txt").exists()


def test_indexing_selects_rows_in_every_column(tmp_path: Path) -> None:
    van = _replace_field(DETECTION, 0, "Van")
    results = read_results(_write(tmp_path, f"{DETECTION}\n{van}\n"))
    vans = results[results.type == "Van"]
    assert vans.type.tolist() == ["Van"]
    assert vans.score.tolist() == [0.93]
    assert vans.bbox.shape == (1, 4)


def test_concat_refuses_to_mix_labels_and_results(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="scores"):
        ObjectLabels.concat([ObjectLabels.empty(), ObjectLabels.empty(with_score=True)])
