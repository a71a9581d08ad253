"""Fit a tracker's score thresholds per class on training sequences (grid search on HOTA).

Why fit at all: the published thresholds (ByteTrack's 0.5 / 0.1 / 0.6, SORT fed detections
scoring >= 0.5) were set for other detectors' score scales; a focal-loss detector scores its
pedestrians lower than its cars (see ``per_class``). Why on *training* sequences: the numbers
a tracker is judged by come from val sequences it was not tuned on. Both trackers get the same
procedure, so a comparison between them stays fair.

Each grid point runs the tracker once over all sequences with the same thresholds for every
class; because association is gated by class, a class's HOTA at that point is what a tracker
for that class alone would get, so the best point per class is read off one pass.

Then a second, shorter stage fits how long each tracker remembers an unmatched track
(``MEMORY``), at every class's chosen thresholds: the temporal detectors' boxes flicker, and a
long memory lets a flickering false box rejoin an old track. The published value comes first,
so it is kept unless another scores higher.

The grid spans 0.1-0.9: the temporal variants rescore the still detector's boxes upward, and
on their training detections both trackers' best car thresholds lay at the old grid's top,
0.7, and SORT's pedestrian one at its bottom, 0.2. (Above 0.9 both lose again.)
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.metrics.tracking import KITTI_TYPE
from roadsight.track.settings import TrackerSettings

_STEPS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)

# Per tracker: the parameter that says how many frames an unmatched track survives, and the
# values tried, the published one first (the reference SORT's max_age 1; ByteTrack's 30).
MEMORY: dict[str, tuple[str, tuple[int, ...]]] = {
    "sort": ("max_age", (1, 2, 3, 5)),
    "bytetrack": ("lost_buffer", (30, 10, 5, 2)),
}


def threshold_grid(tracker: str) -> list[dict[str, float]]:
    """The thresholds tried per tracker (the published defaults lie on the grid).

    SORT: its one input threshold. Ours: the high-stage threshold, the low stage's lower
    bound (or no low stage: ``low_score = high_score``) and the birth threshold (``high`` or
    ``high + 0.1``, at most the grid's top).
    """
    if tracker == "sort":
        return [{"min_score": s} for s in _STEPS]
    if tracker == "bytetrack":
        grid = []
        for high in _STEPS[1:]:
            for low in dict.fromkeys((0.1, 0.2, 0.3, high)):
                if low > high:
                    continue
                for birth in dict.fromkeys((high, min(round(high + 0.1, 2), _STEPS[-1]))):
                    grid.append({"high_score": high, "low_score": low,
                                 "new_track_score": birth})
        return grid
    raise RoadsightError(f"no threshold grid for tracker {tracker!r} (sort, bytetrack)")


def fit_thresholds(det_dir: str | Path, gt_dir: str | Path, seqmap: str | Path,
                   tracker: str, classes: Sequence[str] = ("car", "pedestrian"),
                   base: dict[str, Any] | None = None,
                   grid: list[dict[str, float]] | None = None,
                   memory: Sequence[int] | None = None, workers: int = 1,
                   progress: bool = True) -> TrackerSettings:
    """Per class, the grid point with the highest HOTA on ``seqmap``'s sequences, then the
    best memory (``MEMORY``) at those thresholds.

    ``base``: parameters kept fixed for every class (the settings file's ``settings``; a
    memory parameter named there is not fitted). ``memory``: the values tried (default:
    ``MEMORY``'s; empty: no second stage), the tracker's own value always among them, first.
    ``workers`` > 1 runs that many grid points at once, in processes. Ties go to the earlier
    point. The returned settings record every point's
    HOTA per class under ``fitted``, so the file shows why each value was chosen.
    """
    from roadsight.track.runner import build_tracker

    base = dict(base or {})
    grid = threshold_grid(tracker) if grid is None else grid
    if not grid:
        raise RoadsightError("the threshold grid is empty")
    key, values = MEMORY.get(tracker, ("", ()))
    values = tuple(values if memory is None else memory)
    if key in base or not values:
        values = ()
    else:   # the first stage ran at the tracker's own value: it heads the second stage's list
        default = getattr(build_tracker(tracker, **base).config, key)
        values = (default, *[v for v in values if v != default])
    _check_paths(det_dir, gt_dir, seqmap)
    for point in grid:   # every point checked before the first (slow) pass
        build_tracker(tracker, **{**base, **point})
    for value in values:
        build_tracker(tracker, **{**base, key: value})
    job = partial(_score, det_dir, gt_dir, seqmap, tuple(classes))
    first = [TrackerSettings(tracker, {**base, **point}) for point in grid]
    scores = _run_all(job, first, workers, progress, f"fit {tracker}")
    chosen = {}
    for cls in classes:
        best = max(range(len(grid)), key=lambda k: (scores[k][cls], -k))
        chosen[KITTI_TYPE[cls]] = {"point": best, "HOTA": scores[best][cls]}
    thresholds = {name: dict(grid[c["point"]]) for name, c in chosen.items()}
    fitted: dict[str, Any] = {
        "detections": str(det_dir), "ground_truth": str(gt_dir), "seqmap": str(seqmap),
        "metric": "HOTA (TrackEval, KITTI 2D)", "chosen": chosen,
        "grid": [{**point, **{f"HOTA_{c}": s[c] for c in classes}}
                 for point, s in zip(grid, scores, strict=True)]}
    if values:
        # The first value's scores are the first stage's, read off its best points.
        second = [TrackerSettings(tracker, {**base, key: v}, thresholds) for v in values[1:]]
        later = _run_all(job, second, workers, progress, f"fit {tracker} {key}")
        rows = [{c: chosen[KITTI_TYPE[c]]["HOTA"] for c in classes}, *later]
        for cls in classes:
            best = max(range(len(values)), key=lambda k: (rows[k][cls], -k))
            name = KITTI_TYPE[cls]
            chosen[name].update({key: values[best], "HOTA": rows[best][cls]})
            thresholds[name][key] = values[best]
        fitted["memory"] = [{key: v, **{f"HOTA_{c}": r[c] for c in classes}}
                            for v, r in zip(values, rows, strict=True)]
    return TrackerSettings(tracker=tracker, settings=base, classes=thresholds, fitted=fitted)


def _check_paths(det_dir: str | Path, gt_dir: str | Path, seqmap: str | Path) -> None:
    """A missing input is one error line before the progress bar starts (inside a grid point
    it would surface after the bar had drawn itself, and only once a worker ran): the same
    checks and messages as ``track_folder`` and ``read_seqmap``, run once up front."""
    from roadsight.formats.kitti_tracking import read_seqmap
    from roadsight.track.runner import require_detection_folder

    require_detection_folder(det_dir)
    if not Path(gt_dir).is_dir():
        raise RoadsightError(f"--gt: no such folder: {gt_dir}")
    read_seqmap(seqmap)


def _score(det_dir: str | Path, gt_dir: str | Path, seqmap: str | Path,
           classes: tuple[str, ...], settings: TrackerSettings) -> dict[str, float]:
    """HOTA per class of one settings' tracks of ``seqmap``'s sequences."""
    from roadsight.metrics.tracking import evaluate_kitti_tracking
    from roadsight.track.runner import track_folder

    with tempfile.TemporaryDirectory(prefix="roadsight-fit-") as tmp:
        track_folder(det_dir, Path(tmp), settings.build(), seqmap, progress=False)
        result = evaluate_kitti_tracking(gt_dir, Path(tmp), seqmap, classes=classes)
    return {c: round(float(v["HOTA"]), 3) for c, v in result.classes.items()}


def _run_all(job: Callable[[TrackerSettings], dict[str, float]],
             points: list[TrackerSettings], workers: int, progress: bool,
             desc: str) -> list[dict[str, float]]:
    """``job`` of every point, in order; ``workers`` > 1: in a process pool (each point is
    seconds of single-threaded numpy and TrackEval, so processes scale on idle cores)."""
    bar = partial(tqdm, total=len(points), desc=desc, unit="point", disable=not progress)
    if workers <= 1 or len(points) <= 1:
        return [job(p) for p in bar(points)]
    with ProcessPoolExecutor(min(workers, len(points))) as pool:
        return list(bar(pool.map(job, points)))


def format_fit(settings: TrackerSettings) -> str:
    """The chosen thresholds per class, with their HOTA on the fitting sequences."""
    lines = [f"{settings.tracker}: thresholds chosen on {settings.fitted.get('seqmap', '?')}"]
    for name, own in settings.classes.items():
        chosen = settings.fitted.get("chosen", {}).get(name, {})
        values = ", ".join(f"{k}={v}" for k, v in own.items())
        lines.append(f"  {name:<11} {values}  (HOTA {chosen.get('HOTA', float('nan')):.2f})")
    return "\n".join(lines)
