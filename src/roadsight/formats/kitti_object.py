"""KITTI object labels (``label_2``, 15 fields) and result files (16 fields, with score).

One frame is an :class:`ObjectLabels`: columnar numpy arrays, float64, so the evaluator and
the datasets work on whole columns instead of Python objects per box.

Parsing is built for the evaluator's budget (a KITTI-val-sized set, ~3800 ground-truth and
~3800 result files, read in well under 0.2 s): :func:`read_labels_stacked` reads every file,
joins the texts and hands them to numpy's C parser once, then validates whole columns. Only
when that fast path refuses a file (bad row, odd characters, blank lines inside it) does the
exact line-by-line parser (``kitti_object_lines``) run on that file, and it names the first
bad line in the :class:`~roadsight.core.errors.FormatError`. The line parser is the
definition of the format; the fast path only ever accepts what it accepts (fuzz-tested).

Calibration, images and the folder layout live in sibling modules and are re-exported here,
so ``from roadsight.formats.kitti_object import read_calib`` works as documented.
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object_calib import Calib, read_calib, write_calib
from roadsight.formats.kitti_object_image import read_image, write_image
from roadsight.formats.kitti_object_layout import (
    KittiObjectRoot,
    random_split,
    read_split,
    write_split,
)
from roadsight.formats.kitti_object_lines import (
    LABEL_FIELDS,
    MAX_ABS_OCCLUDED,
    OBJECT_TYPES,
    RESULT_FIELDS,
    RowError,
    canonical_type,
    parse_lines,
)

__all__ = [
    "LABEL_FIELDS",
    "OBJECT_TYPES",
    "RESULT_FIELDS",
    "Calib",
    "KittiObjectRoot",
    "ObjectLabels",
    "StackedLabels",
    "format_rows",
    "random_split",
    "read_calib",
    "read_image",
    "read_labels",
    "read_labels_many",
    "read_labels_stacked",
    "read_results",
    "read_results_many",
    "read_results_stacked",
    "read_split",
    "write_calib",
    "write_image",
    "write_labels",
    "write_results",
    "write_split",
]

_TYPE_DTYPE = "<U14"
# 15 characters: one more than the longest type, so a longer token cannot be cut down to a
# valid type name by numpy's fixed-width strings.
_PARSE_TYPE_DTYPE = "<U15"
# Bytes the fast path accepts; anything else (control characters, non-ASCII) goes to the
# exact line parser, which treats them strictly as part of a token.
_CLEAN_BYTES = bytes(range(0x20, 0x7F)) + b"\t\n\r"
_KNOWN = np.array(OBJECT_TYPES, dtype=_PARSE_TYPE_DTYPE)
_DONTCARE = "DontCare"
_READ_BLOCK = 1 << 16


@dataclasses.dataclass(frozen=True, eq=False)
class ObjectLabels:
    """The objects of one frame (or of many frames, stacked), one numpy array per column.

    ``type`` uses KITTI's spelling (:data:`OBJECT_TYPES`). ``bbox`` is ``x1, y1, x2, y2`` in
    pixels of the original image. ``score`` is set for result files and ``None`` for ground
    truth. Placeholders that KITTI writes for unknown fields (e.g. ``-1000`` locations of
    DontCare rows or of 2D-only detections) are kept as they are.
    """

    type: np.ndarray  # (N,) '<U14'
    truncated: np.ndarray  # (N,) float64, 0..1 (-1 placeholder)
    occluded: np.ndarray  # (N,) int64, 0..3 (-1 placeholder)
    alpha: np.ndarray  # (N,) float64, observation angle (rad)
    bbox: np.ndarray  # (N, 4) float64, x1 y1 x2 y2 (px)
    dimensions: np.ndarray  # (N, 3) float64, h w l (m)
    location: np.ndarray  # (N, 3) float64, x y z in camera coordinates (m)
    rotation_y: np.ndarray  # (N,) float64 (rad)
    score: np.ndarray | None = None  # (N,) float64, higher is more confident

    def __len__(self) -> int:
        return int(self.type.shape[0])

    def __getitem__(self, index: slice | np.ndarray | Sequence[int]) -> ObjectLabels:
        """The rows picked by a slice, an index array or a boolean mask."""
        return ObjectLabels(
            type=self.type[index],
            truncated=self.truncated[index],
            occluded=self.occluded[index],
            alpha=self.alpha[index],
            bbox=self.bbox[index],
            dimensions=self.dimensions[index],
            location=self.location[index],
            rotation_y=self.rotation_y[index],
            score=None if self.score is None else self.score[index],
        )

    def __eq__(self, other: object) -> bool:
        """Exact equality of every column (what the round-trip guarantee promises)."""
        if not isinstance(other, ObjectLabels):
            return NotImplemented
        if (self.score is None) != (other.score is None):
            return False
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self)
            if getattr(self, f.name) is not None
        )

    __hash__ = None  # type: ignore[assignment]  # mutable arrays inside

    @classmethod
    def empty(cls, with_score: bool = False) -> ObjectLabels:
        """A frame with no objects (an empty label file)."""
        return cls._from_matrix(
            np.empty(0, dtype=_TYPE_DTYPE), np.empty((0, RESULT_FIELDS - 1)), with_score
        )

    @classmethod
    def from_rows(cls, rows: Iterable[Sequence[object]], with_score: bool = False) -> ObjectLabels:
        """Build from rows in file order: ``(type, truncated, occluded, alpha, x1, y1, x2, y2,
        h, w, l, x, y, z, rotation_y[, score])``. Nothing is validated here."""
        rows = list(rows)
        width = RESULT_FIELDS if with_score else LABEL_FIELDS
        if any(len(row) != width for row in rows):
            raise ValueError(f"every row needs {width} values")
        types = np.array([canonical_type(str(row[0])) or str(row[0]) for row in rows],
                         dtype=_TYPE_DTYPE).reshape(-1)
        values = np.array([row[1:] for row in rows], dtype=np.float64).reshape(-1, width - 1)
        return cls._from_matrix(types, values, with_score)

    @classmethod
    def concat(cls, parts: Sequence[ObjectLabels]) -> ObjectLabels:
        """Stack several frames' rows into one (all with score or all without)."""
        if not parts:
            return cls.empty()
        scored = {p.score is not None for p in parts}
        if len(scored) != 1:
            raise ValueError("cannot concatenate labels with and without scores")
        return ObjectLabels(**{
            f.name: (np.concatenate([getattr(p, f.name) for p in parts])
                     if getattr(parts[0], f.name) is not None else None)
            for f in dataclasses.fields(cls)
        })

    @classmethod
    def _from_matrix(cls, types: np.ndarray, values: np.ndarray, with_score: bool) -> ObjectLabels:
        # values: (N, 14 or 15) numeric columns in file order, the type column removed.
        occluded = values[:, 1]
        if with_score:  # any number in results; one that is no integer is the placeholder
            whole = (occluded == np.trunc(occluded)) & (np.abs(occluded) <= MAX_ABS_OCCLUDED)
            occluded = np.where(whole, occluded, -1.0)
        return cls(
            type=types.astype(_TYPE_DTYPE, copy=False),
            truncated=values[:, 0].copy(),
            occluded=occluded.astype(np.int64),
            alpha=values[:, 2].copy(),
            bbox=values[:, 3:7].copy(),
            dimensions=values[:, 7:10].copy(),
            location=values[:, 10:13].copy(),
            rotation_y=values[:, 13].copy(),
            score=values[:, 14].copy() if with_score else None,
        )


@dataclasses.dataclass(frozen=True)
class StackedLabels:
    """Many frames' rows in one :class:`ObjectLabels`; frame ``i`` is rows
    ``offsets[i]:offsets[i + 1]``. The evaluator works on this form directly."""

    labels: ObjectLabels
    offsets: np.ndarray  # (F + 1,) int64

    def __len__(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def frame_of_row(self) -> np.ndarray:
        """(N,) int64: the frame index of every row."""
        return np.repeat(np.arange(len(self), dtype=np.int64), np.diff(self.offsets))

    def frames(self) -> list[ObjectLabels]:
        """One :class:`ObjectLabels` per frame (views into the stacked arrays)."""
        lab, cut = self.labels, self.offsets.tolist()
        scored = lab.score is not None
        out = []
        for a, b in itertools.pairwise(cut):
            out.append(ObjectLabels(lab.type[a:b], lab.truncated[a:b], lab.occluded[a:b],
                                    lab.alpha[a:b], lab.bbox[a:b], lab.dimensions[a:b],
                                    lab.location[a:b], lab.rotation_y[a:b],
                                    lab.score[a:b] if scored else None))
        return out


# ----------------------------------------------------------------------------------- reading


def read_labels(path: str | Path) -> ObjectLabels:
    """Read a ground-truth ``label_2`` file (15 fields per row), fully validated."""
    return read_labels_stacked([path]).frames()[0]


def read_results(path: str | Path) -> ObjectLabels:
    """Read a result file (16 fields per row; type, box and score validated)."""
    return read_results_stacked([path]).frames()[0]


def read_labels_many(paths: Sequence[str | Path]) -> list[ObjectLabels]:
    """Read many ``label_2`` files at once (much faster than one :func:`read_labels` each)."""
    return read_labels_stacked(paths).frames()


def read_results_many(paths: Sequence[str | Path]) -> list[ObjectLabels]:
    """Read many result files at once."""
    return read_results_stacked(paths).frames()


def read_labels_stacked(paths: Sequence[str | Path]) -> StackedLabels:
    """Read many ``label_2`` files into one stacked table (see :class:`StackedLabels`)."""
    return _read_stacked(paths, is_result=False)


def read_results_stacked(paths: Sequence[str | Path]) -> StackedLabels:
    """Read many result files into one stacked table (see :class:`StackedLabels`)."""
    return _read_stacked(paths, is_result=True)


def _read_bytes(path: str | Path) -> bytes:
    # os.read skips the buffered-file object; for thousands of small files that halves the
    # time spent outside the parser.
    try:
        fd = os.open(path, os.O_RDONLY)
        try:
            chunks = [os.read(fd, _READ_BLOCK)]
            while len(chunks[-1]) == _READ_BLOCK:
                chunks.append(os.read(fd, _READ_BLOCK))
        finally:
            os.close(fd)
        return b"".join(chunks)
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except OSError as err:
        raise FormatError(path, None, f"cannot read: {err.strerror or err}") from None


def _read_stacked(paths: Sequence[str | Path], is_result: bool) -> StackedLabels:
    datas = [_read_bytes(p) for p in paths]
    parsed = _parse_fast(datas, is_result)
    if parsed is None:
        # Some file is not clean: parse file by file so the first bad one is found (and the
        # exact parser names its line), in the order the paths were given.
        per_file = [_parse_one(p, d, is_result) for p, d in zip(paths, datas, strict=True)]
        counts = [len(lab) for lab in per_file]
        labels = ObjectLabels.concat(per_file) if per_file else ObjectLabels.empty(is_result)
        parsed = labels, counts
    labels, counts = parsed
    offsets = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    return StackedLabels(labels, offsets)


def _parse_one(path: str | Path, data: bytes, is_result: bool) -> ObjectLabels:
    fast = _parse_fast([data], is_result)
    if fast is not None:
        return fast[0]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FormatError(path, data.count(b"\n", 0, err.start) + 1, "not UTF-8 text") from None
    try:
        types, values = parse_lines(text, is_result)
    except RowError as err:
        raise FormatError(path, err.line, err.why) from None
    return ObjectLabels._from_matrix(np.array(types, dtype=_TYPE_DTYPE).reshape(-1),
                                     np.array(values, dtype=np.float64).reshape(len(types), -1),
                                     is_result)


def _parse_fast(datas: Sequence[bytes], is_result: bool) -> tuple[ObjectLabels, list[int]] | None:
    """All files in one numpy parse, or ``None`` when any file needs the exact parser.

    The row count of every file is its number of lines; numpy skips blank lines, so a file
    with a blank line inside makes the totals disagree and is sent to the exact parser.
    """
    width = RESULT_FIELDS if is_result else LABEL_FIELDS
    chunks, counts = [], []
    for data in datas:
        body = data.strip(b" \t\r\n")  # the separators of kitti_object_lines, no more
        if body:
            chunks.append(body)
            counts.append(body.count(b"\n") + 1)
        else:
            counts.append(0)
    if not chunks:
        return ObjectLabels.empty(is_result), counts
    joined = b"\n".join(chunks)
    if joined.translate(None, _CLEAN_BYTES):
        return None
    if b"\r" in joined:
        if joined.count(b"\r") != joined.count(b"\r\n"):
            return None
        joined = joined.replace(b"\r\n", b"\n")
    dtype = np.dtype([("type", _PARSE_TYPE_DTYPE), ("values", np.float64, (width - 1,))])
    try:
        # A BytesIO is numpy's quickest input (C reads it in blocks; a list of lines is
        # converted line by line).
        table = np.loadtxt(io.BytesIO(joined), dtype=dtype, comments=None, ndmin=1,
                           encoding="ascii")
    except ValueError:
        return None
    if table.shape[0] != sum(counts):
        return None
    types = _canonical_types(table["type"])
    values = np.ascontiguousarray(table["values"])  # column checks and copies run faster
    if types is None or _first_invalid_row(types, values, is_result) is not None:
        return None
    return ObjectLabels._from_matrix(types, values, is_result), counts


def _canonical_types(types: np.ndarray) -> np.ndarray | None:
    """KITTI spelling for every type (names compare case-insensitively, as in the devkit);
    ``None`` when some name is not a KITTI type."""
    unknown = ~np.isin(types, _KNOWN)
    if not unknown.any():
        return types
    fixed = [canonical_type(str(name)) for name in types[unknown]]
    if None in fixed:
        return None
    types = types.copy()
    types[unknown] = fixed
    return types


def _first_invalid_row(types: np.ndarray, values: np.ndarray, is_result: bool) -> int | None:
    """Index of the first row breaking a rule of ``kitti_object_lines``, checked by column."""
    occluded = values[:, 1]
    bad = ~np.isfinite(values).all(axis=1)
    bad |= (values[:, 5] < values[:, 3]) | (values[:, 6] < values[:, 4])
    if not is_result:
        bad |= (occluded != np.trunc(occluded)) | (np.abs(occluded) > MAX_ABS_OCCLUDED)
        counted = types != _DONTCARE
        truncated = values[:, 0]
        bad |= counted & ((occluded < 0) | (occluded > 3) | (truncated < 0) | (truncated > 1))
    hits = np.flatnonzero(bad)
    return int(hits[0]) if hits.size else None


# ----------------------------------------------------------------------------------- writing


def write_labels(path: str | Path, labels: ObjectLabels) -> None:
    """Write a ``label_2`` file (15 fields; a score, if any, is not written). Atomic."""
    atomic_write_text(path, format_rows(labels, with_score=False))


def write_results(path: str | Path, labels: ObjectLabels) -> None:
    """Write a result file (16 fields, the score last). Atomic."""
    if labels.score is None:
        raise ValueError("result files need a score for every row")
    atomic_write_text(path, format_rows(labels, with_score=True))


def format_rows(labels: ObjectLabels, with_score: bool) -> str:
    """The file text: one row per line, numbers that read back bit-for-bit.

    A value is written with KITTI's two decimals when those give back exactly the same
    float (so real KITTI files come out as they went in), otherwise as Python's shortest
    round-trip repr. A row that would not read back raises ``ValueError`` (a caller's bug).
    """
    # (N, 14 or 15) numeric columns in file order, as the parser returns them.
    values = np.empty((len(labels), (RESULT_FIELDS if with_score else LABEL_FIELDS) - 1))
    values[:, 0] = labels.truncated
    values[:, 1] = labels.occluded
    values[:, 2] = labels.alpha
    values[:, 3:7] = labels.bbox
    values[:, 7:10] = labels.dimensions
    values[:, 10:13] = labels.location
    values[:, 13] = labels.rotation_y
    if with_score:
        values[:, 14] = labels.score
    types = _canonical_types(labels.type.astype(_PARSE_TYPE_DTYPE))
    bad = None if types is None else _first_invalid_row(types, values, with_score)
    if types is None or bad is not None:
        _raise_unwritable(labels, values, with_score)
    # Two decimals are exact when x is the double nearest to k / 100 (checked without
    # formatting every value twice); huge values take repr so '%.2f' stays within precision.
    with np.errstate(over="ignore", invalid="ignore"):
        cents = np.rint(values * 100.0)
    short = (cents / 100.0 == values) & (np.abs(values) < 1e12)
    lines = []
    for name, row, row_short in zip(types.tolist(), values.tolist(), short.tolist(), strict=True):
        fields = [name, _fmt(row[0], row_short[0]), str(int(row[1]))]
        fields += [_fmt(x, s) for x, s in zip(row[2:], row_short[2:], strict=True)]
        lines.append(" ".join(fields))
    return "".join(line + "\n" for line in lines)


def _fmt(x: float, two_decimals: bool) -> str:
    return f"{x:.2f}" if two_decimals else repr(x)


def _raise_unwritable(labels: ObjectLabels, values: np.ndarray, with_score: bool) -> None:
    for i, (name, row) in enumerate(zip(labels.type.tolist(), values.tolist(), strict=True)):
        line = " ".join([str(name), *(repr(float(x)) for x in row)])
        try:
            parse_lines(line, with_score)
        except RowError as err:
            raise ValueError(f"row {i} would not read back: {err.why}") from None
    raise AssertionError("the column check and the line parser disagree")  # pragma: no cover
