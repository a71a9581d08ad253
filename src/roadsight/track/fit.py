"""Fit a tracker's score thresholds per class on training sequences (grid search on HOTA).

Why fit at all: the published thresholds (ByteTrack's 0.5 / 0.1 / 0.6, SORT fed detections
scoring >= 0.5) were set for other detectors' score scales; a focal-loss detector scores its
pedestrians lower than its cars (see ``per_class``). Why on *training* sequences: the numbers
a tracker is judged by come from val sequences it was not tuned on. Both trackers get the same
procedure, so a comparison between them stays fair.

Each grid point runs the tracker once over all sequences with the same thresholds for every
class; because association is gated by class, a class's HOTA at that point is what a tracker
for that class alone would get, so the best point per class is read off one pass.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.metrics.tracking import KITTI_TYPE
from roadsight.track.settings import TrackerSettings

_STEPS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7)


def threshold_grid(tracker: str) -> list[dict[str, float]]:
    """The thresholds tried per tracker (the published defaults lie on the grid).

    SORT: its one input threshold. Ours: the high-stage threshold, the low stage's lower
    bound (or no low stage: ``low_score = high_score``) and the birth threshold (``high`` or
    ``high + 0.1``).
    """
    if tracker == "sort":
        return [{"min_score": s} for s in _STEPS]
    if tracker == "bytetrack":
        grid = []
        for high in _STEPS[1:]:
            for low in dict.fromkeys((0.1, 0.2, 0.3, high)):
                if low > high:
                    continue
                for birth in (high, round(high + 0.1, 2)):
                    grid.append({"high_score": high, "low_score": low,
                                 "new_track_score": birth})
        return grid
    raise RoadsightError(f"no threshold grid for tracker {tracker!r} (sort, bytetrack)")


def fit_thresholds(det_dir: str | Path, gt_dir: str | Path, seqmap: str | Path,
                   tracker: str, classes: Sequence[str] = ("car", "pedestrian"),
                   base: dict[str, Any] | None = None,
                   grid: list[dict[str, float]] | None = None,
                   progress: bool = True) -> TrackerSettings:
    """Per class, the grid point with the highest HOTA on ``seqmap``'s sequences.

    ``base``: parameters kept fixed for every class (the settings file's ``settings``).
    Ties go to the earlier grid point. The returned settings record every point's HOTA per
    class under ``fitted``, so the file shows why each value was chosen.
    """
    from roadsight.metrics.tracking import evaluate_kitti_tracking
    from roadsight.track.runner import build_tracker, track_folder

    base = dict(base or {})
    grid = threshold_grid(tracker) if grid is None else grid
    if not grid:
        raise RoadsightError("the threshold grid is empty")
    for point in grid:   # every point checked before the first (slow) pass
        build_tracker(tracker, **{**base, **point})
    scores: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="roadsight-fit-") as tmp:
        for k, point in enumerate(tqdm(grid, desc=f"fit {tracker}", unit="point",
                                       disable=not progress)):
            out = Path(tmp) / f"{k:03d}"
            track_folder(det_dir, out, build_tracker(tracker, **{**base, **point}), seqmap,
                         progress=False)
            result = evaluate_kitti_tracking(gt_dir, out, seqmap, classes=tuple(classes))
            scores.append({c: round(float(v["HOTA"]), 3) for c, v in result.classes.items()})
    chosen = {}
    for cls in classes:
        best = max(range(len(grid)), key=lambda k: (scores[k][cls], -k))
        chosen[KITTI_TYPE[cls]] = {"point": best, "HOTA": scores[best][cls]}
    return TrackerSettings(
        tracker=tracker, settings=base,
        classes={name: dict(grid[c["point"]]) for name, c in chosen.items()},
        fitted={"detections": str(det_dir), "ground_truth": str(gt_dir),
                "seqmap": str(seqmap), "metric": "HOTA (TrackEval, KITTI 2D)",
                "chosen": chosen,
                "grid": [{**point, **{f"HOTA_{c}": s[c] for c in classes}}
                         for point, s in zip(grid, scores, strict=True)]},
    )


def format_fit(settings: TrackerSettings) -> str:
    """The chosen thresholds per class, with their HOTA on the fitting sequences."""
    lines = [f"{settings.tracker}: thresholds chosen on {settings.fitted.get('seqmap', '?')}"]
    for name, own in settings.classes.items():
        chosen = settings.fitted.get("chosen", {}).get(name, {})
        values = ", ".join(f"{k}={v}" for k, v in own.items())
        lines.append(f"  {name:<11} {values}  (HOTA {chosen.get('HOTA', float('nan')):.2f})")
    return "\n".join(lines)
