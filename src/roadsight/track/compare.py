"""Tracking on learned detections: SORT and ours on every detector's output, over seeds.

The input is a folder of detection folders as ``roadsight video compare`` writes them:
``base/`` (the still-image detector) and ``<variant>-s<seed>/`` (a temporal variant trained
with that seed), each holding KITTI tracking result files. Every folder is tracked by every
tracker and scored with TrackEval; the scores of one variant's seeds are summarised as
mean ± std (sample std). This is the number chapter 4 is for: whether a temporal detector
makes tracking better, and whether our tracker beats SORT on learned detections too.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from roadsight.core.errors import RoadsightError
from roadsight.metrics.spread import mean_std
from roadsight.track.settings import TrackerSettings

METRICS = ("HOTA", "MOTA", "IDF1", "IDSW")
_SEEDED = re.compile(r"^(?P<variant>.+)-s(?P<seed>\d+)$")


def detection_sources(det_root: str | Path) -> dict[str, list[Path]]:
    """``{variant: [folder per seed]}`` of ``det_root``'s sub-folders (``base`` has one)."""
    det_root = Path(det_root)
    if not det_root.is_dir():
        raise RoadsightError(f"{det_root}: not a folder of detection folders")
    groups: dict[str, list[Path]] = {}
    for folder in sorted(p for p in det_root.iterdir() if p.is_dir()):
        match = _SEEDED.match(folder.name)
        groups.setdefault(match["variant"] if match else folder.name, []).append(folder)
    if not groups:
        raise RoadsightError(f"{det_root}: no detection folders inside (expected base/ and "
                             f"<variant>-s<seed>/ from `roadsight video compare`)")
    return groups


def compare_trackers(det_root: str | Path, gt_dir: str | Path, seqmap: str | Path,
                     out_dir: str | Path, trackers: Sequence[str] = ("sort", "bytetrack"),
                     classes: Sequence[str] = ("car", "pedestrian"),
                     settings: Mapping[str, TrackerSettings] | None = None,
                     fit_root: str | Path | None = None,
                     fit_seqmap: str | Path | None = None,
                     workers: int = 1) -> dict[str, Any]:
    """Track every detection folder with every tracker; mean ± std per variant and class.

    ``settings``: per tracker name, a settings file's content (e.g. thresholds that
    ``track fit`` chose on training sequences); a tracker without one runs its defaults.
    ``fit_root`` (with ``fit_seqmap``, the training sequences): instead, every detection
    folder gets each tracker's per-class thresholds fitted on the same detector's detections
    of the training sequences, ``fit_root/<folder name>/`` — each detector has its own score
    scale (the temporal variants rescore the still detector's boxes), and both trackers get
    the same fit. The fitted files are written beside the tracks,
    ``OUT/<folder>/<tracker>.yaml``. ``workers``: grid points fitted at once (processes).
    """
    from roadsight.core.config import save_config
    from roadsight.metrics.tracking import evaluate_kitti_tracking
    from roadsight.track.fit import fit_thresholds
    from roadsight.track.runner import track_folder

    settings = dict(settings or {})
    if (fit_root is None) != (fit_seqmap is None):
        raise RoadsightError("fitting per detector needs both the training detections' root "
                             "and the training seqmap")
    if fit_root is not None and settings:
        raise RoadsightError("give settings files or a fitting root, not both")
    sources = detection_sources(det_root)
    if fit_root is not None:   # every fitting folder checked before the first (slow) fit
        missing = [f.name for group in sources.values() for f in group
                   if not (Path(fit_root) / f.name).is_dir()]
        if missing:
            raise RoadsightError(f"{fit_root}: no training detections for "
                                 f"{', '.join(missing)} (expected {fit_root}/<folder>/SSSS.txt)")
    rows, used = [], {}
    for variant, folders in sources.items():
        for tracker in trackers:
            per_seed: dict[str, dict[str, list[float]]] = {}
            for folder in folders:
                out = Path(out_dir) / folder.name / tracker
                chosen = settings.get(tracker, TrackerSettings(tracker))
                if fit_root is not None:
                    chosen = fit_thresholds(Path(fit_root) / folder.name, gt_dir, fit_seqmap,
                                            tracker, classes, workers=workers,
                                            progress=False)
                    save_config(chosen, Path(out_dir) / folder.name / f"{tracker}.yaml")
                    used.setdefault(folder.name, {})[tracker] = chosen.classes
                track_folder(folder, out, chosen.build(), seqmap, progress=False)
                result = evaluate_kitti_tracking(gt_dir, out, seqmap, classes=tuple(classes))
                for cls, values in result.classes.items():
                    cell = per_seed.setdefault(cls, {m: [] for m in METRICS})
                    for metric in METRICS:
                        cell[metric].append(float(values[metric]))
            for cls, cell in per_seed.items():
                rows.append({"detections": variant, "tracker": tracker, "class": cls,
                             "runs": len(folders),
                             **{m: [round(x, 2) for x in mean_std(v)] for m, v in cell.items()}})
    if fit_root is None:
        used = {t: {"settings": settings[t].settings, "classes": settings[t].classes}
                for t in trackers if t in settings}
    return {"rows": rows, "margins": _margins(rows, trackers), "tracker_settings": used}


def _margins(rows: list[dict[str, Any]], trackers: Sequence[str]) -> list[dict[str, Any]]:
    """HOTA of the last tracker minus the first (ours - SORT), per detections and class."""
    if len(trackers) < 2:
        return []
    first, last = trackers[0], trackers[-1]
    hota = {(r["detections"], r["tracker"], r["class"]): r["HOTA"][0] for r in rows}
    return [{"detections": d, "class": c, f"{last} - {first}": round(v - hota[d, first, c], 2)}
            for (d, t, c), v in hota.items() if t == last and (d, first, c) in hota]


def format_rows(summary: dict[str, Any]) -> str:
    """One line per (detections, tracker, class): mean ± std of each metric."""
    lines = [f"{'detections':<12}{'tracker':<11}{'class':<12}{'runs':>5}"
             + "".join(f"{m:>16}" for m in METRICS)]
    for row in summary["rows"]:
        cells = "".join(f"{row[m][0]:>9.2f}±{row[m][1]:<6.2f}" for m in METRICS)
        lines.append(f"{row['detections']:<12}{row['tracker']:<11}{row['class']:<12}"
                     f"{row['runs']:>5}{cells}")
    for margin in summary["margins"]:
        key = next(k for k in margin if k not in ("detections", "class"))
        lines.append(f"HOTA {key} on {margin['detections']} {margin['class']}: "
                     f"{margin[key]:+.2f}")
    return "\n".join(lines)
