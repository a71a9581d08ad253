"""KITTI tracking files: ``label_02/SSSS.txt`` labels and results, seqmaps, the folder layout.

One label file holds one sequence, one object per row, 17 space-separated fields::

    frame track_id type truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y

and a results file adds an 18th field, ``score``. Unlike the object benchmark, ``truncated``
is an integer level 0/1/2 here, and the neighbour class of Pedestrian is spelled ``Person``
(the object benchmark's ``Person_sitting``). ``track_id == -1`` marks DontCare rows and
identity-less detections (a detector's output before tracking has -1 on every row).

Labels are read strictly: truncated is a level (-1 only on DontCare rows), occluded 0..3,
the type in the benchmark's spelling. Result files are read as TrackEval reads them: it uses
frame, id, type, box and score and never looks at truncated or occluded, and public detection
files and most trackers write ``-1`` (or ``0.00``) there. So in results those two fields may be
any finite number: a value that is a level is kept, anything else reads as -1 (unknown); and
the type is compared case-insensitively (TrackEval lower-cases it) and stored in KITTI's
spelling. Numbers are decimals (``12``, ``-3.5``, ``.5``, ``1e-3``), as in the object format.

Everything is validated on read with ``FormatError(path, line, why)``; writers run the same
parser over the text they are about to write, so no invalid file can be produced by us.
numpy only (no torch): evaluation and conversion must start fast.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import ObjectLabels
from roadsight.formats.text import DECIMAL, read_format_text

TRACKING_TYPES = (
    "Car", "Van", "Truck", "Pedestrian", "Person", "Cyclist", "Tram", "Misc", "DontCare",
)
LABEL_FIELDS = 17
RESULT_FIELDS = 18
# Object-benchmark spelling that people paste into tracking files by mistake.
_MISSPELLINGS = {"Person_sitting": "Person"}
_BY_LOWER = {name.lower(): name for name in TRACKING_TYPES}
_INT_LIMIT = 2**31  # frames, ids and levels are small; a bigger number is a broken file
_INTEGER = re.compile(r"[+-]?[0-9]+")


@dataclass(frozen=True)
class TrackingLabels:
    """All rows of one sequence, columnar (row ``i`` of every array is one object).

    ``frame`` (N,) int64 0-based; ``track_id`` (N,) int64, -1 = DontCare / no identity;
    ``type`` (N,) '<U14' KITTI tracking spelling; ``truncated`` (N,) int64 level 0/1/2
    (-1 on DontCare rows, and on result rows that give no level); ``occluded`` (N,) int64
    0..3 (-1 likewise); ``alpha``
    (N,); ``bbox`` (N, 4) x1 y1 x2 y2 pixels; ``dimensions`` (N, 3) h w l metres;
    ``location`` (N, 3) x y z camera coordinates; ``rotation_y`` (N,); ``score`` (N,) for
    result files, ``None`` for labels. Floats are float64.
    """

    frame: np.ndarray
    track_id: np.ndarray
    type: np.ndarray
    truncated: np.ndarray
    occluded: np.ndarray
    alpha: np.ndarray
    bbox: np.ndarray
    dimensions: np.ndarray
    location: np.ndarray
    rotation_y: np.ndarray
    score: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @classmethod
    def empty(cls, with_score: bool = False) -> TrackingLabels:
        """A sequence with no rows (a valid file: zero lines)."""
        return cls(
            frame=np.zeros(0, np.int64), track_id=np.zeros(0, np.int64),
            type=np.zeros(0, "<U14"), truncated=np.zeros(0, np.int64),
            occluded=np.zeros(0, np.int64), alpha=np.zeros(0), bbox=np.zeros((0, 4)),
            dimensions=np.zeros((0, 3)), location=np.zeros((0, 3)), rotation_y=np.zeros(0),
            score=np.zeros(0) if with_score else None,
        )

    def select(self, mask: np.ndarray) -> TrackingLabels:
        """The rows where ``mask`` (bool (N,) or integer indices) selects."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return TrackingLabels(**{k: None if v is None else v[mask] for k, v in values.items()})

    def at_frame(self, frame: int) -> TrackingLabels:
        """The rows of one frame."""
        return self.select(self.frame == frame)

    def sorted(self) -> TrackingLabels:
        """Rows ordered by (frame, track_id), the order the KITTI files use."""
        return self.select(np.lexsort((self.track_id, self.frame)))

    @classmethod
    def concat(cls, parts: Sequence[TrackingLabels]) -> TrackingLabels:
        """Rows of all ``parts`` in order; all must agree on having a score or not."""
        if not parts:
            return cls.empty()
        with_score = parts[0].score is not None
        if any((p.score is not None) != with_score for p in parts):
            raise ValueError("cannot concatenate labels with results (score column differs)")
        out = {}
        for f in fields(cls):
            if f.name == "score" and not with_score:
                out[f.name] = None
            else:
                out[f.name] = np.concatenate([getattr(p, f.name) for p in parts])
        return cls(**out)


@dataclass(frozen=True)
class SeqmapEntry:
    """One seqmap row ``SSSS empty 000000 NNNNNN``.

    ``end`` is the number of frames (TrackEval reads the 4th field as the sequence length and
    accepts frames ``0 .. end-1``), ``start`` the first frame (always 0 in KITTI's maps).
    """

    name: str
    start: int
    end: int

    @property
    def n_frames(self) -> int:
        return self.end


# ---------------------------------------------------------------------------- parsing


def _int(token: str, what: str, path: Path, line: int) -> int:
    # int() alone would also take '1_0' or non-ASCII digits.
    if not _INTEGER.fullmatch(token):
        raise FormatError(path, line, f"{what} must be an integer, got {token!r}")
    value = int(token)
    if abs(value) >= _INT_LIMIT:
        raise FormatError(path, line, f"{what} out of range: {token!r}")
    return value


def _float(token: str, what: str, path: Path, line: int) -> float:
    # float() alone would also take '1_0', ' 1' or 'infinity'; a decimal is what KITTI writes.
    if not DECIMAL.fullmatch(token):
        kind = "finite" if token.lower().lstrip("+-") in ("nan", "inf", "infinity") else "a number"
        raise FormatError(path, line, f"{what} must be {kind}, got {token!r}")
    value = float(token)
    if not math.isfinite(value):
        raise FormatError(path, line, f"{what} must be finite, got {token!r}")
    return value


def _result_level(token: str, what: str, levels: range, path: Path, line: int) -> int:
    """A result file's truncated/occluded: any finite number; a level is kept, else -1."""
    value = _float(token, what, path, line)
    return int(value) if value in levels else -1


def _type(token: str, is_result: bool, path: Path, line: int) -> str:
    kind = _BY_LOWER.get(token.lower()) if is_result else token
    if kind not in TRACKING_TYPES:
        hint = (f" (the tracking benchmark spells it {_MISSPELLINGS[token]!r})"
                if token in _MISSPELLINGS else "")
        raise FormatError(path, line, f"unknown type {token!r}{hint}")
    return kind


def _parse(text: str, path: Path, n_fields: int, n_frames: int | None) -> TrackingLabels:
    is_result = n_fields == RESULT_FIELDS
    frames, ids, types, trunc, occ, floats, scores = [], [], [], [], [], [], []
    seen: dict[tuple[int, int], int] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split()
        if not tokens:
            continue  # blank lines (a trailing newline) carry no object
        if len(tokens) != n_fields:
            kind = "labels" if n_fields == LABEL_FIELDS else "results (score last)"
            raise FormatError(path, number,
                              f"expected {n_fields} fields for {kind}, got {len(tokens)}")
        frame = _int(tokens[0], "frame", path, number)
        if frame < 0:
            raise FormatError(path, number, f"frame must be >= 0, got {frame}")
        if n_frames is not None and frame >= n_frames:
            raise FormatError(path, number,
                              f"frame {frame} is past the sequence length ({n_frames} frames)")
        track_id = _int(tokens[1], "track_id", path, number)
        if track_id < -1:
            raise FormatError(path, number, f"track_id must be >= -1, got {track_id}")
        kind = _type(tokens[2], is_result, path, number)
        dont_care = kind == "DontCare"
        if dont_care and track_id != -1:
            raise FormatError(path, number, f"DontCare rows must have track_id -1, got {track_id}")
        if is_result:  # not evaluated: see the module docstring
            truncated = _result_level(tokens[3], "truncated", range(3), path, number)
            occluded = _result_level(tokens[4], "occluded", range(4), path, number)
        else:
            truncated = _int(tokens[3], "truncated (tracking level 0/1/2)", path, number)
            occluded = _int(tokens[4], "occluded", path, number)
            if not (truncated in (0, 1, 2) or (dont_care and truncated == -1)):
                raise FormatError(path, number, f"truncated must be 0, 1 or 2, got {truncated}")
            if not (0 <= occluded <= 3 or (dont_care and occluded == -1)):
                raise FormatError(path, number, f"occluded must be 0..3, got {occluded}")
        values = [_float(tokens[i], _FLOAT_NAMES[i - 5], path, number) for i in range(5, 17)]
        x1, y1, x2, y2 = values[1:5]
        if x2 < x1 or y2 < y1:
            raise FormatError(path, number, f"bbox has x2 < x1 or y2 < y1: {x1} {y1} {x2} {y2}")
        if track_id >= 0:
            if (frame, track_id) in seen:
                raise FormatError(path, number, f"track {track_id} appears twice in frame {frame}"
                                                f" (first on line {seen[frame, track_id]})")
            seen[frame, track_id] = number
        frames.append(frame)
        ids.append(track_id)
        types.append(kind)
        trunc.append(truncated)
        occ.append(occluded)
        floats.append(values)
        if is_result:
            scores.append(_float(tokens[17], "score", path, number))
    if not frames:
        return TrackingLabels.empty(with_score=is_result)
    table = np.asarray(floats, dtype=np.float64)
    return TrackingLabels(
        frame=np.asarray(frames, np.int64), track_id=np.asarray(ids, np.int64),
        type=np.asarray(types, "<U14"), truncated=np.asarray(trunc, np.int64),
        occluded=np.asarray(occ, np.int64), alpha=table[:, 0], bbox=table[:, 1:5],
        dimensions=table[:, 5:8], location=table[:, 8:11], rotation_y=table[:, 11],
        score=np.asarray(scores, np.float64) if is_result else None,
    )


_FLOAT_NAMES = ("alpha", "x1", "y1", "x2", "y2", "h", "w", "l", "x", "y", "z", "rotation_y")


def read_tracking_labels(path: str | Path, n_frames: int | None = None) -> TrackingLabels:
    """Read a 17-field ``label_02`` file; ``n_frames`` (if known) bounds the frame numbers."""
    path = Path(path)
    return _parse(read_format_text(path), path, LABEL_FIELDS, n_frames)


def read_tracking_results(path: str | Path, n_frames: int | None = None) -> TrackingLabels:
    """Read an 18-field results (or detections, ids -1) file; ``score`` is the last field."""
    path = Path(path)
    return _parse(read_format_text(path), path, RESULT_FIELDS, n_frames)


# ---------------------------------------------------------------------------- writing


def _number(value: float) -> str:
    # KITTI's files use 6 decimals; keep that look, but never lose a bit: values that six
    # decimals cannot represent exactly are written with repr (shortest exact form).
    short = f"{value:.6f}"
    return short if float(short) == value else repr(float(value))


def _format(labels: TrackingLabels, with_score: bool) -> str:
    if with_score and labels.score is None:
        raise ValueError("results need a score column (labels.score is None)")
    rows = []
    for i in range(len(labels)):
        numbers = [labels.alpha[i], *labels.bbox[i], *labels.dimensions[i],
                   *labels.location[i], labels.rotation_y[i]]
        if with_score:
            numbers.append(labels.score[i])
        rows.append(" ".join([
            str(int(labels.frame[i])), str(int(labels.track_id[i])), str(labels.type[i]),
            str(int(labels.truncated[i])), str(int(labels.occluded[i])),
            *(_number(float(v)) for v in numbers),
        ]))
    return "".join(row + "\n" for row in rows)


def _write(path: str | Path, labels: TrackingLabels, n_fields: int) -> None:
    path = Path(path)
    text = _format(labels, with_score=n_fields == RESULT_FIELDS)
    _parse(text, path, n_fields, None)  # refuse to write what we would refuse to read
    atomic_write_text(path, text)


def write_tracking_labels(path: str | Path, labels: TrackingLabels) -> None:
    """Write 17-field labels (atomic); ``read_tracking_labels`` gives back equal arrays."""
    _write(path, labels, LABEL_FIELDS)


def write_tracking_results(path: str | Path, labels: TrackingLabels) -> None:
    """Write 18-field results (atomic); track ids may be -1 (detections before tracking)."""
    _write(path, labels, RESULT_FIELDS)


# ---------------------------------------------------------------------------- seqmaps


def read_seqmap(path: str | Path) -> list[SeqmapEntry]:
    """Read ``SSSS empty START END`` rows (END = number of frames, as TrackEval reads it)."""
    path = Path(path)
    entries: list[SeqmapEntry] = []
    names: set[str] = set()
    for number, raw in enumerate(read_format_text(path).splitlines(), start=1):
        tokens = raw.split()
        if not tokens:
            continue
        if len(tokens) != 4:
            raise FormatError(path, number, f"expected 'SSSS empty START END', got {raw!r}")
        name, _, start_text, end_text = tokens
        start = _int(start_text, "start frame", path, number)
        end = _int(end_text, "frame count", path, number)
        if start < 0 or end < start:
            raise FormatError(path, number, f"bad frame range {start}..{end}")
        if name in names:
            raise FormatError(path, number, f"sequence {name!r} listed twice")
        names.add(name)
        entries.append(SeqmapEntry(name, start, end))
    return entries


def write_seqmap(path: str | Path, entries: Iterable[SeqmapEntry]) -> None:
    """Write a seqmap in KITTI's layout (zero-padded 6-digit frame numbers), atomically."""
    text = "".join(f"{e.name} empty {e.start:06d} {e.end:06d}\n" for e in entries)
    atomic_write_text(path, text)


# ---------------------------------------------------------------------------- folder layout


class KittiTrackingRoot:
    """A KITTI tracking folder: ``ROOT/training/{image_02,label_02}`` or ``ROOT/{...}`` itself.

    Seqmaps live beside ``label_02`` as ``evaluate_tracking.seqmap.<split>``, which is where
    TrackEval looks for them when this folder is its ``GT_FOLDER``.
    """

    def __init__(self, root: str | Path) -> None:
        root = Path(root)
        nested = root / "training"
        has_own = (root / "label_02").is_dir() or (root / "image_02").is_dir()
        self.root = nested if nested.is_dir() and not has_own else root

    @property
    def label_dir(self) -> Path:
        return self.root / "label_02"

    @property
    def images_dir(self) -> Path:
        return self.root / "image_02"

    def image_dir(self, seq: str) -> Path:
        return self.images_dir / seq

    def image_path(self, seq: str, frame: int) -> Path:
        return self.image_dir(seq) / f"{frame:06d}.png"

    def label_path(self, seq: str) -> Path:
        return self.label_dir / f"{seq}.txt"

    def seqmap_path(self, split: str) -> Path:
        return self.root / f"evaluate_tracking.seqmap.{split}"

    def sequences(self) -> list[str]:
        """Sequence names that have a label file, else an image folder, sorted."""
        if self.label_dir.is_dir():
            return sorted(p.stem for p in self.label_dir.glob("*.txt"))
        if self.images_dir.is_dir():
            return sorted(p.name for p in self.images_dir.iterdir() if p.is_dir())
        return []

    def frame_count(self, seq: str) -> int | None:
        """Number of images of ``seq`` (None when the sequence has no image folder)."""
        folder = self.image_dir(seq)
        if not folder.is_dir():
            return None
        return sum(1 for _ in folder.glob("*.png"))


# ---------------------------------------------------------------------------- object benchmark view

# Per-frame detection AP on tracking sequences uses the object benchmark's evaluator, whose
# difficulty rules read truncation as a float (Easy <= 0.15, Moderate <= 0.30, Hard <= 0.50).
# Tracking stores a level; 0 -> 0.0, 1 -> 0.5, 2 -> 1.0 makes a partly truncated object count
# only in Hard and a heavily truncated one in none, as in KITTI's own conversion.
TRUNCATION_LEVEL_TO_FLOAT = {-1: -1.0, 0: 0.0, 1: 0.5, 2: 1.0}
TRACKING_TO_OBJECT_TYPE = {"Person": "Person_sitting"}
CONVERSION_NOTE = ("tracking labels scored as object labels: truncation level 0/1/2 -> "
                   "0.0/0.5/1.0 (level 1 counts only in Hard), type Person -> Person_sitting")


def to_object_labels(labels: TrackingLabels) -> ObjectLabels:
    """The same rows in the object benchmark's columns (identity and frame dropped)."""
    truncated = np.vectorize(TRUNCATION_LEVEL_TO_FLOAT.__getitem__, otypes=[np.float64])(
        labels.truncated) if len(labels) else np.zeros(0)
    types = np.asarray([TRACKING_TO_OBJECT_TYPE.get(t, t) for t in labels.type.tolist()],
                       "<U14").reshape(-1)
    return ObjectLabels(
        type=types, truncated=truncated, occluded=labels.occluded.copy(),
        alpha=labels.alpha.copy(), bbox=labels.bbox.copy(),
        dimensions=labels.dimensions.copy(), location=labels.location.copy(),
        rotation_y=labels.rotation_y.copy(),
        score=None if labels.score is None else labels.score.copy(),
    )


def frame_id(seq: str, frame: int) -> str:
    """A tracking frame's name in object-benchmark listings: ``SSSS_NNNNNN``."""
    return f"{seq}_{frame:06d}"


def _split_frames(labels: TrackingLabels, n_frames: int) -> list[ObjectLabels]:
    order = np.argsort(labels.frame, kind="stable")
    ordered = labels.select(order)
    starts = np.searchsorted(ordered.frame, np.arange(n_frames + 1))
    return [to_object_labels(ordered.select(np.arange(starts[f], starts[f + 1])))
            for f in range(n_frames)]


def _sequence_length(root: KittiTrackingRoot, seq: str, labels: TrackingLabels,
                     n_frames: dict[str, int] | None) -> int:
    """Frame count: the caller's (seqmap), else the image folder, else the last label + 1."""
    if n_frames is not None and seq in n_frames:
        return n_frames[seq]
    counted = root.frame_count(seq)
    if counted is not None:
        return counted
    return int(labels.frame.max()) + 1 if len(labels) else 0


def object_frames(root: str | Path | KittiTrackingRoot, sequences: Sequence[str],
                  n_frames: dict[str, int] | None = None) -> list[tuple[str, ObjectLabels]]:
    """Ground truth of every frame of ``sequences`` as ``(SSSS_NNNNNN, ObjectLabels)``.

    Frames without any label row are included (empty ground truth: detections there are
    false positives). See :data:`CONVERSION_NOTE` for how the columns are converted; callers
    that print results should print it too.
    """
    root = root if isinstance(root, KittiTrackingRoot) else KittiTrackingRoot(root)
    out: list[tuple[str, ObjectLabels]] = []
    for seq in sequences:
        limit = None if n_frames is None else n_frames.get(seq)
        labels = read_tracking_labels(root.label_path(seq), n_frames=limit)
        count = _sequence_length(root, seq, labels, n_frames)
        if len(labels) and int(labels.frame.max()) >= count:
            raise FormatError(root.label_path(seq), None,
                              f"labels reach frame {int(labels.frame.max())} but the sequence"
                              f" has {count} frames")
        frames = _split_frames(labels, count)
        out.extend((frame_id(seq, f), frames[f]) for f in range(count))
    return out


def object_results(res_dir: str | Path, frames: Sequence[str]) -> list[ObjectLabels]:
    """Detections for the ``SSSS_NNNNNN`` frames, read from tracking results ``SSSS.txt``.

    A detector's per-frame output on tracking sequences is stored in the tracking results
    format (18 fields, ids -1 or track ids); the list is aligned with ``frames``.
    """
    res_dir = Path(res_dir)
    wanted: dict[str, list[int]] = {}
    for name in frames:
        seq, _, number = name.rpartition("_")
        wanted.setdefault(seq, []).append(int(number))
    per_frame: dict[str, ObjectLabels] = {}
    for seq, numbers in wanted.items():
        results = read_tracking_results(res_dir / f"{seq}.txt")
        split = _split_frames(results, max(max(numbers), int(results.frame.max(initial=-1))) + 1)
        per_frame.update({frame_id(seq, n): split[n] for n in numbers})
    return [per_frame[name] for name in frames]
