"""Fuzzing the KITTI object parser: it raises FormatError and nothing else, and the fast
numpy path agrees with the exact line parser on every input (values, or error and line)."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import (
    ObjectLabels,
    read_labels,
    read_labels_many,
    read_results,
    write_labels,
    write_results,
)
from roadsight.formats.kitti_object_lines import RowError, parse_lines

FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

REAL_ROWS = [
    "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57",
    "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10",
    "Pedestrian 0.34 3 -0.20 712.40 143.00 810.73 307.92 1.89 0.48 1.20 1.84 1.47 8.41 0.01",
]
# Tokens near the edges of the grammar: numbers the parsers must agree on, and near misses.
TOKENS = ["0", "1", "-1", "3", "4", "0.5", "1.5", "-10", "-1000", ".5", "5.", "+2", "1e3",
          "1E-3", "1e", "e1", "1.2.3", "--1", "+-1", "1_0", "0x10", "nan", "NaN", "inf",
          "-inf", "Infinity", "1e999", "١", "½", "Car", "car", "CAR", "Van", "DontCare",
          "Person_sitting", "Person_sittingX", "Bus", "", "#", "\"1\"", "\x00", "\x0c",
          "\xa0", "\ufeff", "é"]
SEPARATORS = [" ", "  ", "\t", " \t ", "\r", "\x0b"]
LINE_ENDS = ["\n", "\r\n", "\n\n", "\r", "\n  \n"]


@pytest.fixture(scope="module")
def scratch() -> Iterator[Path]:
    """One folder reused by every example (hypothesis runs hundreds per test)."""
    with tempfile.TemporaryDirectory() as folder:
        yield Path(folder)


def _exact(text: str, is_result: bool) -> ObjectLabels | RowError:
    try:
        types, values = parse_lines(text, is_result)
    except RowError as err:
        return err
    return ObjectLabels.from_rows([(kind, *row) for kind, row in zip(types, values, strict=True)],
                                  with_score=is_result)


def _assert_agrees(path: Path, data: bytes, is_result: bool) -> None:
    """read_* gives the exact parser's answer (or a FormatError when it cannot even decode)."""
    path.write_bytes(data)
    reader = read_results if is_result else read_labels
    try:
        got: ObjectLabels | FormatError = reader(path)
    except FormatError as err:
        got = err
    try:
        expected = _exact(data.decode("utf-8"), is_result)
    except UnicodeDecodeError:
        assert isinstance(got, FormatError)
        assert "UTF-8" in got.why
        return
    if isinstance(expected, RowError):
        assert isinstance(got, FormatError), f"accepted what the line parser refuses: {data!r}"
        assert (got.line, got.why) == (expected.line, expected.why)
    else:
        assert not isinstance(got, FormatError), f"refused a valid file: {got}"
        assert got == expected


@st.composite
def token_lines(draw: st.DrawFn) -> str:
    """Files of rows of 14..17 fields drawn from tricky tokens, separators and line ends."""
    lines = []
    for _ in range(draw(st.integers(0, 5))):
        n = draw(st.sampled_from([14, 15, 15, 16, 16, 17]))
        first = draw(st.sampled_from(["Car", "car", "DontCare", "Pedestrian", "Bus", "1"]))
        fields = [first] + [draw(st.sampled_from(TOKENS)) for _ in range(n - 1)]
        text = fields[0]
        for field in fields[1:]:
            text += draw(st.sampled_from(SEPARATORS)) + field
        lines.append(text + draw(st.sampled_from(LINE_ENDS)))
    return "".join(lines)


@st.composite
def mutated_real_rows(draw: st.DrawFn) -> str:
    """Real KITTI rows with one field replaced, dropped or duplicated, or lines shuffled."""
    rows = [draw(st.sampled_from(REAL_ROWS)) + " " + draw(st.sampled_from(["", "0.87"]))
            for _ in range(draw(st.integers(1, 4)))]
    index = draw(st.integers(0, len(rows) - 1))
    fields = rows[index].split()
    where = draw(st.integers(0, len(fields) - 1))
    action = draw(st.sampled_from(["replace", "drop", "duplicate", "none"]))
    if action == "replace":
        fields[where] = draw(st.sampled_from(TOKENS))
    elif action == "drop":
        del fields[where]
    elif action == "duplicate":
        fields.insert(where, fields[where])
    rows[index] = " ".join(fields)
    return "\n".join(rows) + draw(st.sampled_from(["", "\n", "\n\n"]))


@FUZZ
@given(data=st.binary(max_size=400))
def test_random_bytes_raise_only_format_error(scratch: Path, data: bytes) -> None:
    for is_result in (False, True):
        _assert_agrees(scratch / "bytes.txt", data, is_result)


@FUZZ
@given(text=st.text(alphabet=st.sampled_from("Car DontCae0123456789.-+eE\n\r\t _xnaif"),
                    max_size=300))
def test_random_characters_agree_with_the_line_parser(scratch: Path, text: str) -> None:
    for is_result in (False, True):
        _assert_agrees(scratch / "chars.txt", text.encode(), is_result)


@FUZZ
@given(text=token_lines())
def test_tricky_tokens_agree_with_the_line_parser(scratch: Path, text: str) -> None:
    for is_result in (False, True):
        _assert_agrees(scratch / "tokens.txt", text.encode(), is_result)


@FUZZ
@given(text=mutated_real_rows())
def test_mutated_real_rows_agree_with_the_line_parser(scratch: Path, text: str) -> None:
    for is_result in (False, True):
        _assert_agrees(scratch / "mutated.txt", text.encode(), is_result)


@FUZZ
@given(texts=st.lists(mutated_real_rows(), min_size=1, max_size=4))
def test_batch_read_agrees_with_reading_one_file_at_a_time(scratch: Path,
                                                           texts: list[str]) -> None:
    paths = []
    for i, text in enumerate(texts):
        paths.append(scratch / f"batch{i}.txt")
        paths[-1].write_text(text)
    singles: list[ObjectLabels | str] = []
    for path in paths:
        try:
            singles.append(read_labels(path))
        except FormatError as err:
            singles.append(str(err))
    first_error = next((s for s in singles if isinstance(s, str)), None)
    try:
        many = read_labels_many(paths)
    except FormatError as err:
        assert str(err) == first_error
    else:
        assert first_error is None
        assert all(m == s for m, s in zip(many, singles, strict=True))


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def object_rows(draw: st.DrawFn, with_score: bool) -> list[object]:
    x1, y1 = draw(finite), draw(finite)
    x2 = draw(st.floats(min_value=x1, allow_infinity=False))
    y2 = draw(st.floats(min_value=y1, allow_infinity=False))
    row = [draw(st.sampled_from(["Car", "Van", "Cyclist", "Tram"])),
           draw(st.floats(0, 1)), draw(st.integers(0, 3)), draw(finite), x1, y1, x2, y2,
           *(draw(finite) for _ in range(7))]
    return [*row, draw(finite)] if with_score else row


@FUZZ
@given(rows=st.lists(object_rows(with_score=True), max_size=4))
def test_any_finite_values_round_trip_exactly(scratch: Path, rows: list[list[object]]) -> None:
    results = ObjectLabels.from_rows(rows, with_score=True)
    write_results(scratch / "results.txt", results)
    assert read_results(scratch / "results.txt") == results
    labels = ObjectLabels.from_rows([row[:15] for row in rows])
    write_labels(scratch / "labels.txt", labels)
    assert read_labels(scratch / "labels.txt") == labels
