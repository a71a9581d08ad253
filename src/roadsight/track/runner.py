"""Run a tracker over detection files (KITTI tracking format, ids -1) and write tracks."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.config import config_from_dict, config_to_dict
from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_tracking import (
    TrackingLabels,
    read_seqmap,
    read_tracking_results,
    write_tracking_results,
)
from roadsight.track.bytetrack import ByteTrackConfig, ByteTracker
from roadsight.track.sort import SortConfig, SortTracker
from roadsight.track.state import FrameTracks, OnlineTracker

TRACKERS = {"sort": (SortTracker, SortConfig), "bytetrack": (ByteTracker, ByteTrackConfig)}


def build_tracker(name: str, **overrides: float | int | bool) -> OnlineTracker:
    """``"sort"`` (the baseline) or ``"bytetrack"`` (ours), with config fields overridden."""
    if name not in TRACKERS:
        raise RoadsightError(f"unknown tracker {name!r}; choose from {', '.join(TRACKERS)}")
    tracker_cls, config_cls = TRACKERS[name]
    known = {f.name for f in fields(config_cls)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise RoadsightError(f"{name} has no parameter {', '.join(unknown)}; "
                             f"it has {', '.join(sorted(known))}")
    # Typed like every config: a string where a number belongs would otherwise reach numpy.
    config = config_from_dict(config_cls, {**config_to_dict(config_cls()), **overrides},
                              where=name)
    return tracker_cls(config)


def track_frames(tracker: OnlineTracker,
                 frames: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]],
                 ) -> Iterator[FrameTracks]:
    """Live use: ``frames`` yields (boxes (N,4), scores (N,), classes (N,)) per frame.

    The tracker is reset first, so one call = one sequence.
    """
    tracker.reset()
    for boxes, scores, classes in frames:
        yield tracker.update(np.asarray(boxes, np.float64).reshape(-1, 4),
                             np.asarray(scores, np.float64).reshape(-1), np.asarray(classes))


def track_sequence(tracker: OnlineTracker, detections: TrackingLabels,
                   n_frames: int | None = None) -> TrackingLabels:
    """Track one sequence of detections (a results table; DontCare rows are ignored).

    Output rows copy the matched detection's fields (type, alpha, 3-D box, score) and replace
    the 2-D box by the track's filtered box and the id by the track id.
    """
    if detections.score is None:
        raise ValueError("detections need scores (a results table, 18 fields)")
    detections = detections.select(detections.type != "DontCare")
    last = int(detections.frame.max()) + 1 if len(detections) else 0
    n_frames = last if n_frames is None else n_frames
    order = np.argsort(detections.frame, kind="stable")
    detections = detections.select(order)
    starts = np.searchsorted(detections.frame, np.arange(n_frames + 1))
    rows: list[TrackingLabels] = []
    tracker.reset()
    for frame in range(n_frames):
        part = detections.select(np.arange(starts[frame], starts[frame + 1]))
        tracks = tracker.update(part.bbox, part.score, part.type)
        if len(tracks) == 0:
            continue
        out = part.select(tracks.detection)
        rows.append(replace(out, track_id=tracks.track_id, bbox=tracks.boxes,
                            frame=np.full(len(tracks), frame, np.int64)))
    return TrackingLabels.concat(rows) if rows else TrackingLabels.empty(with_score=True)


def require_detection_folder(det_dir: str | Path) -> Path:
    """``det_dir`` as a Path, or the one-line error every tracking command gives without it."""
    det_dir = Path(det_dir)
    if not det_dir.is_dir():
        raise RoadsightError(f"{det_dir}: no such folder (expected detection files SSSS.txt)")
    return det_dir


def track_folder(det_dir: str | Path, out_dir: str | Path, tracker: OnlineTracker,
                 seqmap: str | Path | None = None, progress: bool = True) -> list[str]:
    """Track every ``SSSS.txt`` of ``det_dir`` (or the seqmap's sequences) into ``out_dir``.

    With a seqmap, frame numbers are checked against its lengths and every listed sequence
    gets a result file (empty when nothing was tracked), as TrackEval requires.
    """
    det_dir, out_dir = require_detection_folder(det_dir), Path(out_dir)
    if out_dir.resolve() == det_dir.resolve():
        raise RoadsightError(f"{out_dir}: the output folder is the detection folder; the tracks "
                             "would overwrite the detections")
    if seqmap is not None:
        plan = [(e.name, e.n_frames) for e in read_seqmap(seqmap)]
    else:
        plan = [(p.stem, None) for p in sorted(det_dir.glob("*.txt"))]
    if not plan:
        raise RoadsightError(f"no detection files (SSSS.txt) in {det_dir}")
    for name, n_frames in tqdm(plan, desc="tracking", unit="seq", disable=not progress):
        path = det_dir / f"{name}.txt"
        if not path.is_file():
            raise RoadsightError(f"no detection file for sequence {name}: {path}")
        detections = read_tracking_results(path, n_frames=n_frames)
        write_tracking_results(out_dir / f"{name}.txt",
                               track_sequence(tracker, detections, n_frames))
    return [name for name, _ in plan]
