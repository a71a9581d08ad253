"""Write a temporal detector's online output as KITTI tracking detection files (ids -1).

That is the hand-over to the tracker: ``roadsight track run --det OUT`` reads these files,
so any detector (Base or a temporal variant) can be tracked and scored with TrackEval.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roadsight.formats.kitti_tracking import TrackingLabels, write_tracking_results
from roadsight.video.evaluate import stream_sequences

# Object-benchmark class names back to the tracking spelling.
_TRACKING_TYPE = {"Person_sitting": "Person"}


def write_stream(model, root: str | Path, sequences: dict[str, int], out_dir: str | Path,
                 device: str = "cpu") -> list[str]:
    """Stream each sequence and write ``out_dir/SSSS.txt`` (18 fields, track id -1)."""
    out_dir = Path(out_dir)
    for seq, n_frames in sequences.items():
        stream = stream_sequences(model, root, [seq], device, {seq: n_frames}, progress=True)
        parts = []
        for frame, labels in enumerate(stream.detections):
            n = len(labels)
            if n == 0:
                continue
            parts.append(TrackingLabels(
                frame=np.full(n, frame, np.int64), track_id=np.full(n, -1, np.int64),
                type=np.asarray([_TRACKING_TYPE.get(t, t) for t in labels.type], "<U14"),
                truncated=np.zeros(n, np.int64), occluded=np.zeros(n, np.int64),
                alpha=labels.alpha, bbox=labels.bbox, dimensions=labels.dimensions,
                location=labels.location, rotation_y=labels.rotation_y, score=labels.score,
            ))
        table = TrackingLabels.concat(parts) if parts else TrackingLabels.empty(with_score=True)
        write_tracking_results(out_dir / f"{seq}.txt", table)
    return list(sequences)
