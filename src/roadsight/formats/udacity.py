"""Udacity driving data: simulator ``driving_log.csv`` and real-road ``interpolated.csv``.

Both become one columnar :class:`DrivingLog` (numpy float64, resolved image paths, recording
ids), so the steering dataset never needs to know where a log came from.

Why the reader is forgiving about layout but strict about content: simulator logs are written
by many hands (with or without the header of Udacity's sample set, ``,`` or ``, `` between
fields, Windows paths recorded on another machine, bare file names), but a row whose numbers
do not parse or whose images are missing would silently poison training, so those stop the
read with ``path:line: why`` unless the caller explicitly asks to skip missing images.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import IO

import numpy as np

from roadsight.core.atomic import atomic_open
from roadsight.core.errors import FormatError
from roadsight.formats.image import decode_rgb

DRIVING_LOG_COLUMNS = ("center", "left", "right", "steering", "throttle", "brake", "speed")
CAMERAS = ("center", "left", "right")
SIM_STEERING_UNIT = "normalized steering [-1, 1] (x25 deg = wheel angle)"
REAL_STEERING_UNIT = "rad (steering-wheel angle)"
# A gap in the file-name timestamps longer than this starts a new recording (issue 6).
RECORDING_GAP_S = 1.0
_STAMP = re.compile(r"(\d{4})_(\d{2})_(\d{2})_(\d{2})_(\d{2})_(\d{2})_(\d{3})(?:\D*)$")
_EPOCH = datetime(1970, 1, 1)


@dataclass(frozen=True)
class DrivingLogRow:
    """One ``driving_log.csv`` row as the simulator writes it (image paths as given)."""

    center: str
    left: str
    right: str
    steering: float
    throttle: float
    brake: float
    speed: float


@dataclass(frozen=True, eq=False)
class DrivingLog:
    """A whole log, columnar. Row ``i`` is frame ``i`` in file order.

    ``center``/``left``/``right`` hold resolved image paths (``left``/``right`` are ``None``
    for real-road data, which has one camera per log here). ``throttle`` and ``brake`` are NaN
    where the data has none (``has_throttle`` False, real road). ``timestamp`` is seconds since
    1970 (NaN when the file name carries none); ``recording`` numbers the recordings 0, 1, ...
    in file order; ``line`` is each row's line in the source file, for messages.
    """

    path: Path
    center: tuple[str, ...]
    left: tuple[str, ...] | None
    right: tuple[str, ...] | None
    steering: np.ndarray
    throttle: np.ndarray
    brake: np.ndarray
    speed: np.ndarray
    timestamp: np.ndarray
    recording: np.ndarray
    line: np.ndarray
    steering_unit: str = SIM_STEERING_UNIT
    has_throttle: bool = True
    skipped: int = 0

    def __len__(self) -> int:
        return len(self.center)

    def __getitem__(self, block: slice) -> DrivingLog:
        """A contiguous block of rows (time-ordered splits never take random frames)."""
        if not isinstance(block, slice) or block.step not in (None, 1):
            raise TypeError("a DrivingLog is sliced by a contiguous slice, e.g. log[:800]")
        start, stop, _ = block.indices(len(self))
        stop = max(start, stop)
        recording = self.recording[start:stop]
        return DrivingLog(
            path=self.path,
            center=self.center[start:stop],
            left=None if self.left is None else self.left[start:stop],
            right=None if self.right is None else self.right[start:stop],
            steering=self.steering[start:stop],
            throttle=self.throttle[start:stop],
            brake=self.brake[start:stop],
            speed=self.speed[start:stop],
            timestamp=self.timestamp[start:stop],
            recording=recording - recording[0] if len(recording) else recording,
            line=self.line[start:stop],
            steering_unit=self.steering_unit,
            has_throttle=self.has_throttle,
            skipped=self.skipped,
        )

    @property
    def n_recordings(self) -> int:
        return int(self.recording[-1]) + 1 if len(self) else 0

    def recordings(self) -> list[slice]:
        """Row ranges of the recordings, in file order; sequences must stay inside one."""
        if not len(self):
            return []
        cuts = np.flatnonzero(np.diff(self.recording)) + 1
        edges = [0, *cuts.tolist(), len(self)]
        return [slice(a, b) for a, b in itertools.pairwise(edges)]

    def rows(self) -> list[DrivingLogRow]:
        """The rows back as :class:`DrivingLogRow` (resolved paths)."""
        left = self.left if self.left is not None else self.center
        right = self.right if self.right is not None else self.center
        return [
            DrivingLogRow(c, lf, r, float(s), float(t), float(b), float(v))
            for c, lf, r, s, t, b, v in zip(self.center, left, right, self.steering,
                                             self.throttle, self.brake, self.speed, strict=True)
        ]


def udacity_image_name(camera: str, when: datetime) -> str:
    """The simulator's image file name, e.g. ``center_2016_12_01_13_30_48_287.jpg``.

    Writers that want recording boundaries to survive a round trip name their frames this way:
    the reader splits recordings where these timestamps jump.
    """
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, not {camera!r}")
    ms = when.microsecond // 1000
    return f"{camera}_{when:%Y_%m_%d_%H_%M_%S}_{ms:03d}.jpg"


def timestamp_from_name(name: str) -> float:
    """Seconds since 1970 from a simulator file name; NaN when the name carries no timestamp."""
    stem = _basename(name)
    stem = stem.rsplit(".", 1)[0] if "." in stem else stem
    match = _STAMP.search(stem)
    if match is None:
        return math.nan
    year, month, day, hour, minute, second, ms = (int(g) for g in match.groups())
    try:
        when = datetime(year, month, day, hour, minute, second, ms * 1000)
    except ValueError:
        return math.nan
    return (when - _EPOCH) / timedelta(seconds=1)


def write_driving_log(path: str | Path, rows: Sequence[DrivingLogRow],
                      header: bool = False) -> None:
    """Write rows as the simulator does (7 columns, ``.`` decimals, no header by default).

    Floats are written with ``repr`` so that reading gives back exactly the same numbers.
    A log without rows is refused (ValueError): the reader refuses such a file, since training
    or evaluating on zero frames is never what was meant.
    """
    if len(rows) == 0:
        raise ValueError(f"{path}: refusing to write a driving log without rows (the reader "
                         "refuses empty logs)")
    with atomic_open(path, "w") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        if header:
            writer.writerow(DRIVING_LOG_COLUMNS)
        for row in rows:
            writer.writerow(_fields(row))


def _fields(row: DrivingLogRow) -> list[str]:
    return [row.center, row.left, row.right, repr(float(row.steering)),
            repr(float(row.throttle)), repr(float(row.brake)), repr(float(row.speed))]


class DrivingLogAppender:
    """Appends rows to a ``driving_log.csv`` as they come, for a recorder that may be killed.

    The simulator's own recorder appends too, so a killed recording keeps every frame it
    answered. Each row is one ``write`` of the whole line on an ``O_APPEND`` file, then
    ``fsync``: a process killed between rows leaves whole rows only, and a short write (a full
    disk) is cut back off before the error is raised. The file is created with the first row
    (the reader refuses a log without rows); an existing log is continued, after cutting off a
    partial last line that something else (a power cut) left. No header, like
    :func:`write_driving_log`.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rows = 0
        self._fd: int | None = None

    def append(self, row: DrivingLogRow) -> None:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(_fields(row))
        data = buffer.getvalue().encode("utf-8")
        if self._fd is None:
            self._fd = self._open()
        size = os.fstat(self._fd).st_size
        if os.write(self._fd, data) != len(data):
            os.ftruncate(self._fd, size)
            raise OSError(f"{self.path}: short write (disk full?); the row was not recorded")
        os.fsync(self._fd)
        self.rows += 1

    def _open(self) -> int:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":  # the rare case reads the file
            with self.path.open("rb") as handle:
                text = handle.read()
            keep = text.rfind(b"\n") + 1
            if _complete_row(text[keep:]):  # written by hand or another tool: keep it
                os.write(fd, b"\n")
            else:
                warnings.warn(f"{self.path}: cut off a partial last line ({size - keep} "
                              "bytes) before appending", stacklevel=3)
                os.ftruncate(fd, keep)
        return fd

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _complete_row(line: bytes) -> bool:
    """A last line without its newline that still holds the 7 columns, numbers last."""
    fields_ = line.decode("utf-8", "replace").strip().split(",")
    try:
        return len(fields_) >= 7 and all(math.isfinite(float(v)) for v in fields_[3:7])
    except ValueError:
        return False


def read_driving_log(path: str | Path, skip_missing: bool = False) -> DrivingLog:
    """Read a simulator ``driving_log.csv`` into a :class:`DrivingLog`.

    Image paths are resolved as given (absolute, or relative to the csv's folder); when that
    file does not exist the image is looked up by file name (splitting on ``/`` and ``\\``) in
    the csv's ``IMG/`` folder, then in the csv's folder. A row with a missing image raises
    :class:`FormatError`, or with ``skip_missing`` is dropped and counted in ``skipped``.
    Extra trailing columns are ignored with one warning. A log left without rows (an empty
    file, only a header, every row skipped) is a FormatError: nothing may train on zero frames.
    """
    path = Path(path)
    records = _csv_records(path)
    resolver = _ImageResolver(path.parent)
    cols: dict[str, list] = {name: [] for name in (*DRIVING_LOG_COLUMNS, "line")}
    skipped = extra_rows = 0
    for index, (line, fields_) in enumerate(records):
        if index == 0 and _is_header(fields_):
            continue
        if len(fields_) < len(DRIVING_LOG_COLUMNS):
            raise FormatError(path, line, f"expected {len(DRIVING_LOG_COLUMNS)} columns ("
                              f"{','.join(DRIVING_LOG_COLUMNS)}), got {len(fields_)}")
        if len(fields_) > len(DRIVING_LOG_COLUMNS):
            extra_rows += 1
        numbers = [_number(path, line, name, text)
                   for name, text in zip(DRIVING_LOG_COLUMNS[3:], fields_[3:7], strict=True)]
        images = []
        for camera, raw in zip(CAMERAS, fields_[:3], strict=True):
            if not raw:
                raise FormatError(path, line, f"empty {camera} image path")
            images.append(resolver.resolve(raw))
        if any(found is None for found in images):
            if skip_missing:
                skipped += 1
                continue
            camera, raw = next((c, r) for c, r, f in zip(CAMERAS, fields_, images, strict=False)
                               if f is None)
            raise FormatError(path, line, f"{camera} image not found: {raw!r} (also looked for "
                              f"it by name in {resolver.folders_text}); use skip_missing / "
                              "--skip-missing to drop such rows")
        for name, value in zip(CAMERAS, images, strict=True):
            cols[name].append(value)
        for name, value in zip(DRIVING_LOG_COLUMNS[3:], numbers, strict=True):
            cols[name].append(value)
        cols["line"].append(line)
    _require_rows(path, len(cols["line"]), skipped, resolver)
    if extra_rows:
        warnings.warn(f"{path}: {extra_rows} rows have more than {len(DRIVING_LOG_COLUMNS)} "
                      "columns; the extra trailing columns are ignored", stacklevel=2)
    stamps = np.array([timestamp_from_name(c) for c in cols["center"]], dtype=np.float64)
    return DrivingLog(
        path=path,
        center=tuple(cols["center"]),
        left=tuple(cols["left"]),
        right=tuple(cols["right"]),
        steering=np.array(cols["steering"], dtype=np.float64),
        throttle=np.array(cols["throttle"], dtype=np.float64),
        brake=np.array(cols["brake"], dtype=np.float64),
        speed=np.array(cols["speed"], dtype=np.float64),
        timestamp=stamps,
        recording=recording_ids(stamps),
        line=np.array(cols["line"], dtype=np.int64),
        steering_unit=SIM_STEERING_UNIT,
        has_throttle=True,
        skipped=skipped,
    )


INTERPOLATED_COLUMNS = ("timestamp", "frame_id", "filename", "angle", "speed")
REAL_CAMERAS = ("center_camera", "left_camera", "right_camera")


def read_interpolated(path: str | Path, camera: str = "center_camera",
                      skip_missing: bool = False) -> DrivingLog:
    """Read a Udacity real-road ``interpolated.csv`` for one camera into a :class:`DrivingLog`.

    Rows of the three cameras are interleaved; only ``frame_id == camera`` is kept. ``angle``
    (radians) becomes ``steering``; there is no throttle (NaN, ``has_throttle`` False).
    Timestamps (ns) give the recording boundaries, like the simulator's file names.
    """
    if camera not in REAL_CAMERAS:
        raise ValueError(f"camera must be one of {REAL_CAMERAS}, not {camera!r}")
    path = Path(path)
    records = _csv_records(path)
    if not records:
        raise FormatError(path, None, "empty interpolated.csv (no header)")
    head_line, head = records[0]
    names = [h.strip().lower() for h in head]
    missing = [c for c in INTERPOLATED_COLUMNS if c not in names]
    if missing:
        raise FormatError(path, head_line, f"header lacks column(s) {', '.join(missing)}")
    at = {c: names.index(c) for c in INTERPOLATED_COLUMNS}
    resolver = _ImageResolver(path.parent)
    center, steering, speed, stamps, lines = [], [], [], [], []
    skipped = 0
    for line, fields_ in records[1:]:
        if len(fields_) < len(names):
            raise FormatError(path, line, f"expected {len(names)} columns, got {len(fields_)}")
        if fields_[at["frame_id"]] != camera:
            continue
        try:
            stamp_ns = int(fields_[at["timestamp"]])
        except ValueError:
            raise FormatError(path, line, f"timestamp is not an integer (ns): "
                              f"{fields_[at['timestamp']]!r}") from None
        angle = _number(path, line, "angle", fields_[at["angle"]])
        velocity = _number(path, line, "speed", fields_[at["speed"]])
        raw = fields_[at["filename"]]
        found = resolver.resolve(raw) if raw else None
        if found is None:
            if skip_missing:
                skipped += 1
                continue
            raise FormatError(path, line, f"image not found: {raw!r} (also looked for it by name "
                              f"in {resolver.folders_text}); use skip_missing / --skip-missing")
        center.append(found)
        steering.append(angle)
        speed.append(velocity)
        stamps.append(stamp_ns / 1e9)
        lines.append(line)
    _require_rows(path, len(lines), skipped, resolver, f"empty log (no {camera} rows)")
    stamp_array = np.array(stamps, dtype=np.float64)
    nan = np.full(len(center), np.nan)
    return DrivingLog(
        path=path, center=tuple(center), left=None, right=None,
        steering=np.array(steering, dtype=np.float64), throttle=nan, brake=nan.copy(),
        speed=np.array(speed, dtype=np.float64), timestamp=stamp_array,
        recording=recording_ids(stamp_array), line=np.array(lines, dtype=np.int64),
        steering_unit=REAL_STEERING_UNIT, has_throttle=False, skipped=skipped,
    )


def read_steering_log(path: str | Path, skip_missing: bool = False) -> DrivingLog:
    """Read either kind of log: a folder (holding ``driving_log.csv`` or ``interpolated.csv``)
    or a csv file; ``interpolated.csv`` is recognised by its ``frame_id`` header column."""
    path = Path(path)
    if path.is_dir():
        for name in ("driving_log.csv", "interpolated.csv"):
            if (path / name).is_file():
                path = path / name
                break
        else:
            raise FormatError(path, None, "folder holds neither driving_log.csv nor "
                              "interpolated.csv")
    if not path.is_file():
        raise FormatError(path, None, "no such file")
    with open(path, "rb") as handle:
        first = handle.readline(4096)
    if b"frame_id" in first:
        return read_interpolated(path, skip_missing=skip_missing)
    return read_driving_log(path, skip_missing=skip_missing)


def recording_ids(timestamps: np.ndarray, gap_s: float = RECORDING_GAP_S) -> np.ndarray:
    """Recording number of each frame: a new one starts where the time jumps by more than
    ``gap_s`` or runs backwards. Frames without a timestamp (NaN) continue the current one."""
    stamps = np.asarray(timestamps, dtype=np.float64)
    if len(stamps) == 0:
        return np.zeros(0, dtype=np.int64)
    starts = np.zeros(len(stamps), dtype=bool)
    last = math.nan
    for i, t in enumerate(stamps):
        if math.isnan(t):
            continue
        if not math.isnan(last) and (t - last > gap_s or t < last):
            starts[i] = True
        last = t
    return np.cumsum(starts).astype(np.int64)


def read_camera_image(source: str | Path | IO[bytes], where: str | None = None) -> np.ndarray:
    """An image file (or open binary stream) as RGB uint8 ``H x W x 3`` — never BGR, the
    simulator sends RGB. Unreadable, truncated or oversized (a decompression bomb) ->
    FormatError naming ``where``/the path; the decoder is KITTI's too (``formats/image.py``).
    """
    return decode_rgb(source, where or str(source))


def decode_jpeg(data: bytes, where: str = "<bytes>") -> np.ndarray:
    """JPEG/PNG bytes (e.g. one simulator telemetry frame) as RGB uint8."""
    return read_camera_image(io.BytesIO(data), where)


# ----------------------------------------------------------------------------------------------


def _csv_records(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, stripped fields) for every non-blank csv record of ``path``."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except IsADirectoryError:
        raise FormatError(path, None, "is a folder, not a csv file") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as problem:
        line = data[: problem.start].count(b"\n") + 1
        raise FormatError(path, line, "not UTF-8 text") from None
    if "\x00" in text:
        raise FormatError(path, text[: text.index("\x00")].count("\n") + 1, "NUL byte in text")
    reader = csv.reader(io.StringIO(text, newline=""), skipinitialspace=True, strict=True)
    records = []
    try:
        for fields_ in reader:
            line = reader.line_num
            stripped = [f.strip() for f in fields_]
            if any(stripped):
                records.append((line, stripped))
    except csv.Error as problem:
        raise FormatError(path, reader.line_num, f"malformed csv: {problem}") from None
    if not records:
        raise FormatError(path, None, "empty log (no rows)")
    return records


def _require_rows(path: Path, kept: int, skipped: int, resolver: _ImageResolver,
                  empty: str = "empty log (no rows, only a header)") -> None:
    """Refuse a log that kept no rows: an empty log must stop a run, not train on nothing."""
    if kept:
        return
    if skipped:
        raise FormatError(path, None, f"all {skipped} rows were skipped: none of their images "
                          f"were found (looked as written and by name in "
                          f"{resolver.folders_text})")
    raise FormatError(path, None, empty)


def _is_header(fields_: list[str]) -> bool:
    """Udacity's sample set starts with ``center,left,right,steering,...``."""
    return [f.lower() for f in fields_[:3]] == list(CAMERAS)


def _number(path: Path, line: int, name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FormatError(path, line, f"{name} is not a number: {text!r}") from None
    if not math.isfinite(value):
        raise FormatError(path, line, f"{name} is not finite: {text!r}")
    return value


def _basename(raw: str) -> str:
    """The file name of a path written on any OS (``/`` or ``\\`` separators)."""
    return re.split(r"[\\/]", raw)[-1]


class _ImageResolver:
    """Find an image as written in a log, or by its file name next to the log."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.fallbacks = [folder / "IMG", folder]
        self._listings: dict[Path, set[str]] = {}
        self.folders_text = " and ".join(str(f) for f in self.fallbacks)

    def _listing(self, folder: Path) -> set[str]:
        if folder not in self._listings:
            try:
                self._listings[folder] = set(os.listdir(folder))
            except OSError:
                self._listings[folder] = set()
        return self._listings[folder]

    def resolve(self, raw: str) -> str | None:
        direct = Path(raw) if os.path.isabs(raw) else self.folder / raw
        if _is_file(direct):
            return str(direct)
        name = _basename(raw)
        if not name:
            return None
        for folder in self.fallbacks:
            if name in self._listing(folder) and _is_file(folder / name):
                return str(folder / name)
        return None


def _is_file(path: Path) -> bool:
    try:
        return os.path.isfile(path)
    except (OSError, ValueError):
        return False


__all__ = [
    "CAMERAS",
    "DRIVING_LOG_COLUMNS",
    "REAL_STEERING_UNIT",
    "SIM_STEERING_UNIT",
    "DrivingLog",
    "DrivingLogRow",
    "decode_jpeg",
    "read_camera_image",
    "read_driving_log",
    "read_interpolated",
    "read_steering_log",
    "recording_ids",
    "timestamp_from_name",
    "udacity_image_name",
    "write_driving_log",
]
