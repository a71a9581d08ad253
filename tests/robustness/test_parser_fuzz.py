"""Fuzzing the three file parsers a user feeds: KITTI object, KITTI tracking, Udacity logs.

Each parser, given anything at all, either raises ``FormatError`` (one line, starting with the
file's path) or returns columns that the matching writer writes and the parser reads back
exactly — and that writer output is a fixed point. Inputs are mostly *near-valid*: real rows
with one token replaced, dropped, duplicated or swapped, odd separators and line ends, blank
lines, a BOM, a cut-off tail; plus random bytes and random unicode text.

The default run fuzzes every parser with 1000 cases; ``-m slow`` runs 20000. The cases are
counted and printed at the end of the run ("fuzzed N cases of <parser>").
"""

from __future__ import annotations

import dataclasses
import warnings
from collections import Counter, defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import read_labels, read_results, write_labels, write_results
from roadsight.formats.kitti_tracking import (
    read_tracking_labels,
    read_tracking_results,
    write_tracking_labels,
    write_tracking_results,
)
from roadsight.formats.udacity import read_driving_log, udacity_image_name, write_driving_log

BUDGETS = [pytest.param(1000, id="1000"),
           pytest.param(20000, id="20000", marks=pytest.mark.slow)]

OBJECT_ROWS = [
    "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57",
    "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10",
    "Pedestrian 0.34 3 -0.20 712.40 143.00 810.73 307.92 1.89 0.48 1.20 1.84 1.47 8.41 0.01",
    "Cyclist 1.00 1 -2.46 1106.99 166.43 1241.00 317.39 1.76 0.59 1.77 4.55 1.53 6.24 -1.81",
    # result rows: a score after the 15 label fields, and 2D-only placeholders
    "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57 0.93",
    "Van -1 -1 -10 100.0 120.0 180.5 160.25 -1 -1 -1 -1000 -1000 -1000 -10 0.0123456789",
]
TRACKING_ROWS = [
    "0 -1 DontCare -1 -1 -10.000000 219.310000 188.490000 245.500000 218.560000 -1000.000000"
    " -1000.000000 -1000.000000 -10.000000 -1.000000 -1.000000 -1.000000",
    "0 0 Van 0 0 -1.793451 296.744956 161.752147 455.226042 292.372804 2.000000 1.823255"
    " 4.433886 -4.552284 1.858523 13.410495 -2.115488",
    "1 0 Van 0 0 -1.796862 294.898777 156.024256 452.199718 284.621269 2.000000 1.823255"
    " 4.433886 -4.650955 1.766774 13.581945 -2.121565",
    "3 2 Pedestrian 1 2 -0.2 712.4 143.0 810.73 307.92 1.89 0.48 1.2 1.84 1.47 8.41 0.01",
    # results: a score last; detections before tracking carry id -1
    "0 0 Van 0 0 -1.793451 296.744956 161.752147 455.226042 292.372804 2.000000 1.823255"
    " 4.433886 -4.552284 1.858523 13.410495 -2.115488 0.97",
    "2 -1 Car 0 0 -10 10 20 30.5 40 -1 -1 -1 -1000 -1000 -1000 -10 0.5",
    "2 5 Person 2 3 0 0 0 0 0 1 1 1 1 1 1 1 1e-9",
]
# Tokens at the edges of number/type/path grammars, and classic parser killers.
TRICKY = [
    "", "0", "-0", "1", "-1", "-2", "2", "3", "4", "+1", ".5", "5.", "1e3", "1E-3", "1e", "e1",
    "1.2.3", "--1", "1_0", "0x10", "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e308",
    "-1e308", "1e309", "4.9e-324", "2147483647", "2147483648", "-2147483649", "9" * 30,
    "9" * 5000, "0." + "0" * 400 + "1", "١", "½", "é", "🚗", "\x00", "\x0c", "\x0b", "\x1c",
    "\x85", "\xa0", "\u2028", "\ufeff", "\ud7ff", '"', '""', "'", ",", ";", '"a,b"', "#",
    "Car", "car", "CAR", "Van", "Person", "Person_sitting", "DontCare", "dontcare", "Bus",
    "center", "IMG/", "..", "/", "\\", "C:\\", "missing.jpg",
]
LINE_ENDS = ["\n", "\n", "\n", "\r\n", "\r", "\n\n", "\n \t\n"]
WHITESPACE_SEPARATORS = [" ", " ", " ", "  ", "\t", " \t "]
CSV_SEPARATORS = [",", ",", ", ", " ,"]

Reader = Callable[[Path], Any]
Writer = Callable[[Path, Any], None]


def _tokens() -> st.SearchStrategy[str]:
    return st.one_of(
        st.sampled_from(TRICKY),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(2**70), 2**70).map(str),
        st.text(max_size=6),
    )


@st.composite
def near_valid_files(draw: st.DrawFn, rows: list[str], separators: list[str],
                     field_split: str | None = None) -> bytes:
    """Mostly real rows with a few edits; sometimes random bytes or random text.

    Rows are cut into fields on ``field_split`` (None: runs of whitespace), edited, and
    joined again with one of ``separators``.
    """
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(st.binary(max_size=300))
    if kind == 1:
        return draw(st.text(max_size=200)).encode("utf-8")
    lines = [draw(st.sampled_from(rows)) for _ in range(draw(st.integers(0, 5)))]
    table = [line.split(field_split) for line in lines]
    for _ in range(draw(st.integers(0, 3)) if table else 0):
        fields = table[draw(st.integers(0, len(table) - 1))]
        where = draw(st.integers(0, max(len(fields) - 1, 0)))
        edit = draw(st.sampled_from(["replace", "replace", "drop", "duplicate", "swap", "insert"]))
        if edit == "replace" and fields:
            fields[where] = draw(_tokens())
        elif edit == "drop" and fields:
            del fields[where]
        elif edit == "duplicate" and fields:
            fields.insert(where, fields[where])
        elif edit == "swap" and len(fields) > 1:
            other = draw(st.integers(0, len(fields) - 1))
            fields[where], fields[other] = fields[other], fields[where]
        elif edit == "insert":
            fields.insert(where, draw(_tokens()))
    text = ""
    for fields in table:
        separator = draw(st.sampled_from(separators))
        text += separator.join(fields) + draw(st.sampled_from(LINE_ENDS))
    if draw(st.booleans()):
        text = text.rstrip("\r\n")  # no newline after the last row
    if draw(st.integers(0, 9)) == 0:
        text = "\ufeff" + text
    data = text.encode("utf-8")
    if data and draw(st.integers(0, 9)) == 0:
        data = data[: draw(st.integers(0, len(data) - 1))]  # a file cut off mid-write
    return data


def _assert_same_columns(a: Any, b: Any) -> None:
    """Every column equal, dtype included (NaN equals NaN: missing timestamps are NaN)."""
    assert type(a) is type(b)
    for column in dataclasses.fields(a):
        x, y = getattr(a, column.name), getattr(b, column.name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype, column.name
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), column.name
        else:
            assert x == y, column.name


def _check_one(path: Path, data: bytes, read: Reader, write: Writer, counts: Counter[str],
               compare: Callable[[Any, Any], None] = _assert_same_columns) -> None:
    """FormatError (one line, naming the file) or an exact round trip through the writer."""
    path.write_bytes(data)
    counts["cases"] += 1
    try:
        parsed = read(path)
    except FormatError as err:
        counts["refused"] += 1
        message = str(err)
        assert message.startswith(str(path)), message
        assert "\n" not in message and "\r" not in message, f"error is not one line: {message!r}"
        return
    first, second = path.with_name("written-1" + path.suffix), path.with_name("written-2"
                                                                           + path.suffix)
    write(first, parsed)
    again = read(first)
    compare(parsed, again)
    write(second, again)
    assert second.read_bytes() == first.read_bytes(), "writer output is not a fixed point"
    counts["parsed"] += 1


def _fuzz(budget: int, strategy: st.SearchStrategy[bytes], body: Callable[[bytes], None]) -> None:
    @settings(max_examples=budget, deadline=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(data=strategy)
    def run(data: bytes) -> None:
        body(data)

    run()


@pytest.mark.parametrize("budget", BUDGETS)
def test_kitti_object_parsers_raise_only_format_error_and_round_trip(
        budget: int, scratch: Path, fuzz_counts: defaultdict[str, Counter[str]]) -> None:
    labels, results = fuzz_counts["kitti_object.read_labels"], fuzz_counts[
        "kitti_object.read_results"]
    before = labels["cases"], results["cases"]

    def body(data: bytes) -> None:
        _check_one(scratch / "label.txt", data, read_labels, write_labels, labels)
        _check_one(scratch / "result.txt", data, read_results, write_results, results)

    _fuzz(budget, near_valid_files(OBJECT_ROWS, WHITESPACE_SEPARATORS), body)
    assert labels["cases"] - before[0] >= budget and results["cases"] - before[1] >= budget
    assert labels["parsed"] and labels["refused"] and results["parsed"] and results["refused"]


@pytest.mark.parametrize("budget", BUDGETS)
def test_kitti_tracking_parsers_raise_only_format_error_and_round_trip(
        budget: int, scratch: Path, fuzz_counts: defaultdict[str, Counter[str]]) -> None:
    labels, results = fuzz_counts["kitti_tracking.read_tracking_labels"], fuzz_counts[
        "kitti_tracking.read_tracking_results"]
    before = labels["cases"], results["cases"]

    def body(data: bytes) -> None:
        _check_one(scratch / "0000.txt", data, read_tracking_labels, write_tracking_labels,
                   labels)
        _check_one(scratch / "0001.txt", data, read_tracking_results, write_tracking_results,
                   results)

    _fuzz(budget, near_valid_files(TRACKING_ROWS, WHITESPACE_SEPARATORS), body)
    assert labels["cases"] - before[0] >= budget and results["cases"] - before[1] >= budget
    assert labels["parsed"] and labels["refused"] and results["parsed"] and results["refused"]


def _udacity_recording(folder: Path) -> list[str]:
    """Images of two recordings (a 60 s gap) and one without a timestamp; rows naming them in
    the ways real logs do: relative, bare names, Windows and absolute paths, a header."""
    from datetime import datetime, timedelta

    (folder / "IMG").mkdir()
    starts = [datetime(2016, 12, 1, 13, 30, 48, 287000), datetime(2016, 12, 1, 13, 31, 48, 0)]
    frames = [start + timedelta(milliseconds=100 * i) for start in starts for i in range(2)]
    names = [[udacity_image_name(camera, when) for camera in ("center", "left", "right")]
             for when in frames]
    for triple in names:
        for name in triple:
            (folder / "IMG" / name).write_bytes(b"")  # the reader only needs them to exist
    (folder / "frame.jpg").write_bytes(b"")
    windows = "C:\\Users\\sim\\Desktop\\IMG\\"
    return [
        "center,left,right,steering,throttle,brake,speed",
        ",".join(f"IMG/{n}" for n in names[0]) + ",0,0,0,2.937039",
        ", ".join(names[1]) + ", -0.05, 0.9, 0, 30.1903",
        ",".join(windows + n for n in names[2]) + ",0.25,1,0,30.19",
        ",".join(str(folder / "IMG" / n) for n in names[3]) + ",-1,0,0.5,1e-3",
        "frame.jpg,frame.jpg,frame.jpg,1.0,0.0,0.0,0.0",
        '"IMG/' + names[0][0] + '",IMG/' + names[0][1] + ",IMG/" + names[0][2] + ",0,0,0,0,extra",
    ]


def _assert_same_log(a: Any, b: Any) -> None:
    """The same frames (resolved paths, numbers, timestamps, recordings); line numbers and the
    skip count describe the source file, not the frames, so they may differ."""
    assert (a.center, a.left, a.right) == (b.center, b.left, b.right)
    for name in ("steering", "throttle", "brake", "speed", "timestamp", "recording"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), name
    assert (a.steering_unit, a.has_throttle) == (b.steering_unit, b.has_throttle)


@pytest.mark.parametrize("budget", BUDGETS)
def test_udacity_driving_log_raises_only_format_error_and_round_trips(
        budget: int, scratch: Path, fuzz_counts: defaultdict[str, Counter[str]]) -> None:
    logs = {skip: fuzz_counts[f"udacity.read_driving_log(skip_missing={skip})"]
            for skip in (False, True)}
    before = {skip: counts["cases"] for skip, counts in logs.items()}
    rows = _udacity_recording(scratch)

    def body(data: bytes) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "extra trailing columns are ignored"
            for skip_missing in (False, True):
                _check_one(scratch / "driving_log.csv", data,
                           lambda path, skip=skip_missing: read_driving_log(path, skip),
                           lambda path, log: write_driving_log(path, log.rows()),
                           logs[skip_missing],
                           compare=_assert_same_log)

    _fuzz(budget, near_valid_files(rows, CSV_SEPARATORS, field_split=","), body)
    for skip, counts in logs.items():
        assert counts["cases"] - before[skip] >= budget
        assert counts["parsed"] and counts["refused"]


@pytest.mark.parametrize(("text", "why"), [
    ("", "no rows"),
    ("\n \n", "no rows"),
    ("center,left,right,steering,throttle,brake,speed\n", "no rows"),
])
def test_a_driving_log_without_rows_is_refused_naming_the_file(text: str, why: str,
                                                               scratch: Path) -> None:
    """The one rule for empty logs: reading one is a FormatError (nothing may train on zero
    frames), so writing one is refused too and every log the writer writes reads back."""
    path = scratch / "driving_log.csv"
    path.write_text(text)
    with pytest.raises(FormatError, match=why) as caught:
        read_driving_log(path)
    assert str(caught.value).startswith(str(path))
    with pytest.raises(ValueError, match="without rows"):
        write_driving_log(scratch / "again.csv", [])
    assert not (scratch / "again.csv").exists()


def test_driving_log_with_every_image_missing_is_refused_even_when_skipping(
        scratch: Path) -> None:
    path = scratch / "driving_log.csv"
    path.write_text("a.jpg,b.jpg,c.jpg,0,0,0,0\nd.jpg,e.jpg,f.jpg,0,0,0,0\n")
    with pytest.raises(FormatError, match="all 2 rows were skipped") as caught:
        read_driving_log(path, skip_missing=True)
    assert str(caught.value).startswith(str(path))
