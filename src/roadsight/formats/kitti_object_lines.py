"""The KITTI object row format, line by line: the exact definition of what a valid file is.

``kitti_object`` parses whole data sets with numpy in one go; when that fast path refuses a
file, this parser reads it again to name the first bad line. Both implement the rules below
(the fuzz tests hold them to it):

- lines are separated by ``\\n``; fields by runs of spaces, tabs or carriage returns (so
  CRLF files read); blank lines are skipped;
- ground truth has 15 fields, results 16 (the score last); every field after the type is a
  decimal number (``12``, ``-3.5``, ``.5``, ``1e-3``; no ``nan``, ``inf``, ``0x..``, ``1_0``);
- the type is a KITTI type, compared case-insensitively as the devkit does, and stored in
  KITTI's spelling; boxes have ``x2 >= x1`` and ``y2 >= y1``;
- ground truth has an integer occluded, and other than DontCare also occluded in 0..3 and
  truncated in [0, 1]. DontCare rows and result rows carry placeholders (-1, -10, -1000) in
  the fields a box does not define, so those fields are only required to be numbers;
- result rows: the devkit reads truncated and occluded into a variable it never uses, so
  they may be any number. An occluded that is not an integer (or is beyond int32) reads as
  -1, the placeholder, because the column is an integer one.
"""

from __future__ import annotations

import math
import re

from roadsight.formats.text import DECIMAL

OBJECT_TYPES = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc",
                "DontCare")
LABEL_FIELDS = 15
RESULT_FIELDS = 16
FIELD_NAMES = ("type", "truncated", "occluded", "alpha", "x1", "y1", "x2", "y2", "h", "w", "l",
               "x", "y", "z", "rotation_y", "score")

_BY_LOWER = {name.lower(): name for name in OBJECT_TYPES}
_SEPARATORS = re.compile(r"[ \t\r]+")
# Occluded is written as an integer; anything beyond this is not an occlusion level or a
# placeholder but garbage that would not fit the int64 column.
MAX_ABS_OCCLUDED = 2**31


class RowError(Exception):
    """A rule broken on a line (1-based); ``kitti_object`` turns it into a FormatError."""

    def __init__(self, line: int, why: str) -> None:
        super().__init__(f"line {line}: {why}")
        self.line = line
        self.why = why


def canonical_type(name: str) -> str | None:
    """KITTI's spelling of an object type, or ``None`` if ``name`` is not one."""
    return _BY_LOWER.get(name.lower()) if name.isascii() else None


def parse_lines(text: str, is_result: bool) -> tuple[list[str], list[list[float]]]:
    """Types and numeric columns (file order, type removed) of every row in ``text``.

    Raises :class:`RowError` for the first line that breaks a rule of the module docstring.
    """
    width = RESULT_FIELDS if is_result else LABEL_FIELDS
    types: list[str] = []
    rows: list[list[float]] = []
    for number, line in enumerate(text.split("\n"), start=1):
        tokens = _SEPARATORS.split(line.strip(" \t\r"))
        if tokens == [""]:
            continue
        try:
            kind, values = _parse_row(tokens, width, is_result)
        except _Invalid as why:
            raise RowError(number, str(why)) from None
        types.append(kind)
        rows.append(values)
    return types, rows


class _Invalid(Exception):
    """Why a row is invalid, before its line number is attached."""


def _parse_row(tokens: list[str], width: int, is_result: bool) -> tuple[str, list[float]]:
    if len(tokens) != width:
        missing_score = is_result and len(tokens) == LABEL_FIELDS
        raise _Invalid(f"{len(tokens)} fields, expected {width}"
                       + (" (the score is missing)" if missing_score else ""))
    kind = canonical_type(tokens[0])
    if kind is None:
        raise _Invalid(f"unknown object type {tokens[0]!r} (expected one of "
                       f"{', '.join(OBJECT_TYPES)})")
    values = [_number(token, index) for index, token in enumerate(tokens[1:], start=1)]
    truncated, occluded = values[0], values[1]
    if not is_result and not is_occlusion_integer(occluded):
        raise _Invalid(f"occluded must be an integer, got {tokens[2]!r}")
    x1, y1, x2, y2 = values[3:7]
    # tokens[0] is the type, so tokens[4:8] are x1 y1 x2 y2.
    if x2 < x1:
        raise _Invalid(f"x2 < x1 ({tokens[6]} < {tokens[4]})")
    if y2 < y1:
        raise _Invalid(f"y2 < y1 ({tokens[7]} < {tokens[5]})")
    if not is_result and kind != "DontCare":
        if occluded not in (0, 1, 2, 3):
            raise _Invalid(f"occluded must be 0, 1, 2 or 3, got {tokens[2]}")
        if not 0.0 <= truncated <= 1.0:
            raise _Invalid(f"truncated must lie in [0, 1], got {tokens[1]}")
    return kind, values


def is_occlusion_integer(occluded: float) -> bool:
    """Whether an occluded value fits the int64 column exactly (the rule for ground truth)."""
    return occluded == math.trunc(occluded) and abs(occluded) <= MAX_ABS_OCCLUDED


def _number(token: str, index: int) -> float:
    if not DECIMAL.fullmatch(token):
        raise _Invalid(f"field {index + 1} ({FIELD_NAMES[index]}) is not a number: {token!r}")
    value = float(token)
    if not math.isfinite(value):
        raise _Invalid(f"field {index + 1} ({FIELD_NAMES[index]}) is out of range: {token}")
    return value
