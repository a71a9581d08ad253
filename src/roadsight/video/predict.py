"""Write a temporal detector's online output as KITTI tracking detection files (ids -1).

That is the hand-over to the tracker: ``roadsight track run --det OUT`` reads these files,
so any detector (Base or a temporal variant) can be tracked and scored with TrackEval.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roadsight.formats.kitti_tracking import TrackingLabels, write_tracking_results
from roadsight.video.evaluate import StreamResult, stream_sequences

# Object-benchmark class names back to the tracking spelling.
_TRACKING_TYPE = {"Person_sitting": "Person"}


def write_stream(model, root: str | Path, sequences: dict[str, int], out_dir: str | Path,
                 device: str = "cpu") -> list[str]:
    """Stream each sequence and write ``out_dir/SSSS.txt`` (18 fields, track id -1)."""
    for seq, n_frames in sequences.items():
        stream = stream_sequences(model, root, [seq], device, {seq: n_frames}, progress=True)
        write_stream_result(stream, {seq: n_frames}, out_dir)
    return list(sequences)


def write_stream_result(stream: StreamResult, sequences: dict[str, int],
                        out_dir: str | Path) -> None:
    """Write an already streamed result as one ``out_dir/SSSS.txt`` per sequence.

    ``stream.frame_ids`` are ``SSSS_NNNNNN`` (``formats.kitti_tracking.object_frames``); every
    sequence of ``sequences`` gets a file, empty when nothing was detected in it.
    """
    out_dir = Path(out_dir)
    parts: dict[str, list[TrackingLabels]] = {seq: [] for seq in sequences}
    for name, labels in zip(stream.frame_ids, stream.detections, strict=True):
        seq, _, number = name.rpartition("_")
        n = len(labels)
        if n == 0 or seq not in parts:
            continue
        parts[seq].append(TrackingLabels(
            frame=np.full(n, int(number), np.int64), track_id=np.full(n, -1, np.int64),
            type=np.asarray([_TRACKING_TYPE.get(t, t) for t in labels.type], "<U14"),
            truncated=np.zeros(n, np.int64), occluded=np.zeros(n, np.int64),
            alpha=labels.alpha, bbox=labels.bbox, dimensions=labels.dimensions,
            location=labels.location, rotation_y=labels.rotation_y, score=labels.score,
        ))
    for seq, tables in parts.items():
        table = TrackingLabels.concat(tables) if tables else \
            TrackingLabels.empty(with_score=True)
        write_tracking_results(out_dir / f"{seq}.txt", table)
