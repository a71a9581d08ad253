"""Files as other tools write them: a corpus of real-world variants the parsers must accept,
next to the ones they must refuse.

The fuzz tests generate rows from our own grammar, so they can never notice that the grammar
is stricter than the files people have. This corpus is written from the readers of record:

- KITTI object results: the devkit's ``evaluate_object.cpp`` reads truncated and occluded of
  a detection into a variable it never uses (any number), the score is any double;
- KITTI tracking results: TrackEval's ``Kitti2DBox`` (``_load_simple_text_file``) uses frame,
  id, class (lower-cased), the box and the score, and never reads truncated or occluded of a
  tracker's rows; public detection files and most trackers write ``-1`` there;
- ground truth stays strict in both formats: its truncation and occlusion decide what counts.

Every accepted case is read by the public readers and, for the object format, by the exact
line parser too (the fast numpy path must agree with it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import read_labels, read_results, write_results
from roadsight.formats.kitti_object_lines import RowError, parse_lines
from roadsight.formats.kitti_tracking import (
    read_tracking_labels,
    read_tracking_results,
    write_tracking_results,
)

# ------------------------------------------------------------------ KITTI object (16 / 15 fields)

OBJ_BOX = "-10 100 100 200 180 -1 -1 -1 -1000 -1000 -1000 -10"
OBJ_LABEL = "0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57"

# (case, file text, (truncated, occluded, score) of the first row)
OBJECT_RESULTS_ACCEPTED = [
    ("2D-only detector, -1 placeholders", f"Car -1 -1 {OBJ_BOX} 0.95\n", (-1.0, -1, 0.95)),
    ("0.00 in both unused fields", f"Car 0.00 0.00 {OBJ_BOX} 0.5\n", (0.0, 0, 0.5)),
    ("non-integer occluded reads as -1", f"Car 0.3 0.5 {OBJ_BOX} 0.5\n", (0.3, -1, 0.5)),
    ("huge occluded reads as -1", f"Car 0 1e12 {OBJ_BOX} 0.5\n", (0.0, -1, 0.5)),
    ("score above 1 (a logit)", f"Car -1 -1 {OBJ_BOX} 12.7\n", (-1.0, -1, 12.7)),
    ("negative score", f"Pedestrian -1 -1 {OBJ_BOX} -3.25\n", (-1.0, -1, -3.25)),
    ("scientific notation", "Car -1 -1 -1.0E+01 1.0e+02 1e2 2.0e2 1.8e+02 -1 -1 -1 -1e3 -1e3"
     " -1e3 -1e1 9.5e-01\n", (-1.0, -1, 0.95)),
    ("CRLF line ends", f"Car -1 -1 {OBJ_BOX} 0.9\r\nVan -1 -1 {OBJ_BOX} 0.8\r\n",
     (-1.0, -1, 0.9)),
    ("trailing blanks and tabs", f"Car -1 -1 {OBJ_BOX} 0.9   \t\nVan\t-1 -1 {OBJ_BOX} 0.8 \n\n",
     (-1.0, -1, 0.9)),
    ("no final newline", f"Car -1 -1 {OBJ_BOX} 0.9", (-1.0, -1, 0.9)),
    ("lower-case type (the devkit compares case-insensitively)", f"car -1 -1 {OBJ_BOX} 0.9\n",
     (-1.0, -1, 0.9)),
    ("DontCare row in a result file", f"DontCare -1 -1 {OBJ_BOX} 0\n", (-1.0, -1, 0.0)),
]

OBJECT_LABELS_ACCEPTED = [
    ("KITTI's own rows", f"Car {OBJ_LABEL}\n"
     "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10\n"),
    ("DontCare placeholders in every field", f"DontCare -1 -1 {OBJ_BOX}\n"),
    ("CRLF and trailing blanks", f"Car {OBJ_LABEL}  \r\nPedestrian {OBJ_LABEL}\t\r\n"),
    ("scientific notation", "Car 0 0 1.85e0 3.8763E+02 181.54 423.81 203.12 1.67 1.87 3.69"
     " -1.653e1 2.39 58.49 1.57\n"),
    ("truncation and occlusion at the edges", "Car 1 3 " + OBJ_LABEL.split(" ", 2)[2] + "\n"),
]

# (case, file text, what the error says): labels stay strict.
OBJECT_LABELS_REFUSED = [
    ("placeholder truncation outside DontCare", f"Car -1 -1 {OBJ_BOX}\n",
     "occluded must be 0, 1, 2 or 3, got -1"),
    ("truncation above 1", "Car 1.5 0 " + OBJ_LABEL.split(" ", 2)[2] + "\n",
     "truncated must lie in [0, 1], got 1.5"),
    ("occlusion 4", "Car 0 4 " + OBJ_LABEL.split(" ", 2)[2] + "\n",
     "occluded must be 0, 1, 2 or 3, got 4"),
    ("non-integer occlusion", "Car 0 0.5 " + OBJ_LABEL.split(" ", 2)[2] + "\n",
     "occluded must be an integer, got '0.5'"),
    ("a score in a label file", f"Car {OBJ_LABEL} 0.9\n", "16 fields, expected 15"),
    ("unknown type", f"Bus {OBJ_LABEL}\n", "unknown object type 'Bus'"),
    ("nan", "Car 0 0 nan " + OBJ_LABEL.split(" ", 3)[3] + "\n", "is not a number: 'nan'"),
    ("x2 < x1 quotes x2 and x1", "Car 0.00 0 -1.57 587.00 173.33 500.00 200.00 1.5 1.6 3.9"
     " 1 1.7 20 -1.6\n", "x2 < x1 (500.00 < 587.00)"),
    ("y2 < y1 quotes y2 and y1", "Car 0.00 0 -1.57 587.00 173.33 614.00 150.00 1.5 1.6 3.9"
     " 1 1.7 20 -1.6\n", "y2 < y1 (150.00 < 173.33)"),
]

OBJECT_RESULTS_REFUSED = [
    ("the score is missing", f"Car -1 -1 {OBJ_BOX}\n", "(the score is missing)"),
    ("x2 < x1", "Car -1 -1 -10 200 100 100 180 -1 -1 -1 -1000 -1000 -1000 -10 0.9\n",
     "x2 < x1 (100 < 200)"),
    ("nan score", f"Car -1 -1 {OBJ_BOX} nan\n", "(score) is not a number"),
    ("infinite score", f"Car -1 -1 {OBJ_BOX} 1e999\n", "(score) is out of range"),
    ("unknown type", f"Bus -1 -1 {OBJ_BOX} 0.9\n", "unknown object type 'Bus'"),
]


def _ids(cases: list[tuple]) -> list[str]:
    return [case[0] for case in cases]


def _file(tmp_path: Path, text: str, name: str = "000000.txt") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode())
    return path


@pytest.mark.parametrize(("case", "text", "first"), OBJECT_RESULTS_ACCEPTED,
                         ids=_ids(OBJECT_RESULTS_ACCEPTED))
def test_object_result_files_as_tools_write_them_are_accepted(
        tmp_path: Path, case: str, text: str, first: tuple[float, int, float]) -> None:
    results = read_results(_file(tmp_path, text))
    assert (results.truncated[0], results.occluded[0], results.score[0]) == first
    assert results.bbox[0].tolist() == [100.0, 100.0, 200.0, 180.0]
    types, rows = parse_lines(text, is_result=True)   # the exact parser agrees
    assert len(types) == len(results) and rows[0][0] == first[0]
    # What we read, we write back in a form we read again identically.
    write_results(tmp_path / "again.txt", results)
    assert read_results(tmp_path / "again.txt") == results


@pytest.mark.parametrize(("case", "text"), OBJECT_LABELS_ACCEPTED,
                         ids=_ids(OBJECT_LABELS_ACCEPTED))
def test_object_label_variants_are_accepted(tmp_path: Path, case: str, text: str) -> None:
    labels = read_labels(_file(tmp_path, text))
    assert len(labels) == len([line for line in text.splitlines() if line.strip()])
    assert labels.score is None
    parse_lines(text, is_result=False)


@pytest.mark.parametrize(("case", "text", "why"), OBJECT_LABELS_REFUSED,
                         ids=_ids(OBJECT_LABELS_REFUSED))
def test_object_labels_stay_strict(tmp_path: Path, case: str, text: str, why: str) -> None:
    with pytest.raises(FormatError) as caught:
        read_labels(_file(tmp_path, text))
    assert caught.value.line == 1 and why in caught.value.why, caught.value.why
    with pytest.raises(RowError, match=r".*"):
        parse_lines(text, is_result=False)


@pytest.mark.parametrize(("case", "text", "why"), OBJECT_RESULTS_REFUSED,
                         ids=_ids(OBJECT_RESULTS_REFUSED))
def test_object_results_that_no_reader_could_score_are_refused(tmp_path: Path, case: str,
                                                               text: str, why: str) -> None:
    with pytest.raises(FormatError) as caught:
        read_results(_file(tmp_path, text))
    assert caught.value.line == 1 and why in caught.value.why, caught.value.why


# ------------------------------------------------------------------ KITTI tracking (18 / 17)

TRK_BOX = "-10 100 100 200 180 -1 -1 -1 -1000 -1000 -1000 -10"
TRK_LABEL = ("0 3 Car 1 2 -1.5 10.000000 20.5 110.25 80 1.5 1.6 3.9 1.0 1.7 20.0 -1.57")

# (case, file text, (type, truncated, occluded, score) of the first row)
TRACKING_RESULTS_ACCEPTED = [
    ("the issue's public detection row", f"0 -1 Car -1 -1 {TRK_BOX} 0.95\n",
     ("Car", -1, -1, 0.95)),
    ("0.00 in both unused fields", f"0 -1 Car 0.00 0.00 {TRK_BOX} 0.95\n", ("Car", 0, 0, 0.95)),
    ("object-benchmark float truncation reads as -1", f"0 4 Car 0.37 1.5 {TRK_BOX} 0.9\n",
     ("Car", -1, -1, 0.9)),
    ("levels are kept", f"0 4 Van 2 3 {TRK_BOX} 0.9\n", ("Van", 2, 3, 0.9)),
    ("out-of-range numbers read as -1", f"0 4 Car 7 -10 {TRK_BOX} 0.9\n", ("Car", -1, -1, 0.9)),
    ("score above 1", f"0 4 Car -1 -1 {TRK_BOX} 41.5\n", ("Car", -1, -1, 41.5)),
    ("negative score", f"0 4 Car -1 -1 {TRK_BOX} -0.25\n", ("Car", -1, -1, -0.25)),
    ("scientific notation", "0 4 Car -1 -1 -1e1 1.0e+02 1e2 2E2 1.8e+02 -1 -1 -1 -1e3 -1e3 -1e3"
     " -1e1 9.5e-01\n", ("Car", -1, -1, 0.95)),
    ("lower-case type, as TrackEval compares", f"0 4 car -1 -1 {TRK_BOX} 0.9\n"
     f"0 5 PEDESTRIAN -1 -1 {TRK_BOX} 0.8\n", ("Car", -1, -1, 0.9)),
    ("CRLF line ends", f"0 -1 Car -1 -1 {TRK_BOX} 0.9\r\n1 -1 Car -1 -1 {TRK_BOX} 0.9\r\n",
     ("Car", -1, -1, 0.9)),
    ("trailing blanks and tabs", f"0 -1 Car -1 -1 {TRK_BOX} 0.9 \t \n\n\t\n",
     ("Car", -1, -1, 0.9)),
    ("DontCare result row with -1/-10/-1000", f"0 -1 DontCare -1 -1 {TRK_BOX} 0\n",
     ("DontCare", -1, -1, 0.0)),
]

TRACKING_LABELS_ACCEPTED = [
    ("KITTI's DontCare row", "0 -1 DontCare -1 -1 -10.000000 219.310000 188.490000 245.500000"
     " 218.560000 -1000.000000 -1000.000000 -1000.000000 -10.000000 -1.000000 -1.000000"
     " -1.000000\n" + TRK_LABEL + "\n"),
    ("CRLF and trailing blanks", TRK_LABEL + "  \r\n" + "1" + TRK_LABEL[1:] + "\t\r\n"),
    ("scientific notation in the float fields",
     "0 3 Car 1 2 -1.5e0 1e1 20.5 1.1025E+02 80 1.5 1.6 3.9 1.0 1.7 2e1 -1.57\n"),
]

TRACKING_LABELS_REFUSED = [
    ("placeholder truncation outside DontCare", f"0 3 Car -1 -1 {TRK_BOX}\n",
     "truncated must be 0, 1 or 2, got -1"),
    ("float truncation", f"0 3 Car 0.00 0 {TRK_BOX}\n",
     "truncated (tracking level 0/1/2) must be an integer, got '0.00'"),
    ("occlusion 4", f"0 3 Car 0 4 {TRK_BOX}\n", "occluded must be 0..3, got 4"),
    ("lower-case type in ground truth", f"0 3 car 0 0 {TRK_BOX}\n", "unknown type 'car'"),
    ("object-benchmark spelling", f"0 3 Person_sitting 0 0 {TRK_BOX}\n", "spells it 'Person'"),
    ("a score in a label file", f"0 3 Car 0 0 {TRK_BOX} 0.9\n", "expected 17 fields"),
]

TRACKING_RESULTS_REFUSED = [
    ("the score is missing", f"0 -1 Car -1 -1 {TRK_BOX}\n", "expected 18 fields"),
    ("frame written as a float", f"0.0 -1 Car -1 -1 {TRK_BOX} 0.9\n",
     "frame must be an integer, got '0.0'"),
    ("digit grouping is not a KITTI number", f"0 -1 Car -1 -1 {TRK_BOX} 1_0\n",
     "score must be a number, got '1_0'"),
    ("nan score", f"0 -1 Car -1 -1 {TRK_BOX} nan\n", "score must be finite"),
    ("nan in an unused field", f"0 -1 Car nan -1 {TRK_BOX} 0.9\n", "truncated must be finite"),
    ("text in an unused field", f"0 -1 Car x -1 {TRK_BOX} 0.9\n",
     "truncated must be a number, got 'x'"),
    ("x2 < x1", "0 -1 Car -1 -1 -10 200 100 100 180 -1 -1 -1 -1000 -1000 -1000 -10 0.9\n",
     "bbox has x2 < x1"),
    ("track id below -1", f"0 -2 Car -1 -1 {TRK_BOX} 0.9\n", "track_id must be >= -1"),
    ("unknown type", f"0 -1 Bus -1 -1 {TRK_BOX} 0.9\n", "unknown type 'Bus'"),
]


@pytest.mark.parametrize(("case", "text", "first"), TRACKING_RESULTS_ACCEPTED,
                         ids=_ids(TRACKING_RESULTS_ACCEPTED))
def test_tracking_result_files_as_tools_write_them_are_accepted(
        tmp_path: Path, case: str, text: str, first: tuple[str, int, int, float]) -> None:
    results = read_tracking_results(_file(tmp_path, text, "0000.txt"))
    row = (str(results.type[0]), int(results.truncated[0]), int(results.occluded[0]),
           float(results.score[0]))
    assert row == first
    np.testing.assert_array_equal(results.bbox[0], [100.0, 100.0, 200.0, 180.0])
    write_tracking_results(tmp_path / "0001.txt", results)   # and it writes back
    again = read_tracking_results(tmp_path / "0001.txt")
    for name in ("frame", "track_id", "type", "truncated", "occluded", "bbox", "score"):
        np.testing.assert_array_equal(getattr(again, name), getattr(results, name))


@pytest.mark.parametrize(("case", "text"), TRACKING_LABELS_ACCEPTED,
                         ids=_ids(TRACKING_LABELS_ACCEPTED))
def test_tracking_label_variants_are_accepted(tmp_path: Path, case: str, text: str) -> None:
    labels = read_tracking_labels(_file(tmp_path, text, "0000.txt"))
    assert len(labels) == len([line for line in text.splitlines() if line.strip()])


@pytest.mark.parametrize(("case", "text", "why"), TRACKING_LABELS_REFUSED,
                         ids=_ids(TRACKING_LABELS_REFUSED))
def test_tracking_labels_stay_strict(tmp_path: Path, case: str, text: str, why: str) -> None:
    with pytest.raises(FormatError) as caught:
        read_tracking_labels(_file(tmp_path, text, "0000.txt"))
    assert caught.value.line == 1 and why in caught.value.why, caught.value.why


@pytest.mark.parametrize(("case", "text", "why"), TRACKING_RESULTS_REFUSED,
                         ids=_ids(TRACKING_RESULTS_REFUSED))
def test_tracking_results_that_no_reader_could_score_are_refused(tmp_path: Path, case: str,
                                                                 text: str, why: str) -> None:
    with pytest.raises(FormatError) as caught:
        read_tracking_results(_file(tmp_path, text, "0000.txt"))
    assert caught.value.line == 1 and why in caught.value.why, caught.value.why
