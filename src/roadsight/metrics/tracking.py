"""KITTI 2D tracking evaluation through TrackEval (HOTA, CLEAR MOT, IDF1).

We do not reimplement the metrics: the PyPI ``trackeval`` 1.3.0 package is the reference
(its KITTI rules: GT with occlusion > 2 or truncation > 0 and neighbour classes — Van for Car,
Person for Pedestrian — are distractors; unmatched predictions <= 25 px high or more than half
inside a DontCare box are removed). What we add:

- inputs are validated with our own readers first, so a broken file is reported as
  ``path:line: why`` and not as a TrackEval stack trace;
- TrackEval insists on its own folder layout (``GT/label_02``, ``GT/evaluate_tracking.seqmap.
  <split>``, ``TRACKERS/<name>/data``) and defaults to folders inside site-packages. We build that
  layout from symlinks in a temporary folder and pass every folder explicitly, so nothing is
  written into site-packages or beside the user's files;
- TrackEval's console chatter is captured, so the command prints only our table / JSON.

Reported numbers follow TrackEval's printout: HOTA, DetA, AssA, LocA are the mean over the 19
IoU thresholds alpha = 0.05 ... 0.95, in percent; MOTA, MOTP, IDF1 in percent; IDSW, Frag, MT,
ML are counts (MT/ML: trajectories tracked > 80% / < 20% of their length).
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_tracking import (
    KittiTrackingRoot,
    SeqmapEntry,
    object_frames,
    object_results,
    read_seqmap,
    read_tracking_labels,
    read_tracking_results,
    write_seqmap,
)

PROTOCOL = "trackeval-kitti-2d"
TRACKEVAL_CLASSES = ("car", "pedestrian")
METRIC_KEYS = ("HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDSW", "Frag", "MT", "ML",
               "IDF1")
_COUNT_KEYS = ("IDSW", "Frag", "MT", "ML")
# TrackEval's class names -> the KITTI label type they score.
KITTI_TYPE = {"car": "Car", "pedestrian": "Pedestrian"}
# TrackEval only accepts these split names in the seqmap file name; the name is cosmetic for
# us (the user's seqmap lists the sequences), so we always use one of them.
_SPLIT = "training"
_TRACKER = "roadsight"


@dataclass(frozen=True)
class TrackingResult:
    """Per class (TrackEval's lower-case names) the eleven headline numbers, plus provenance."""

    classes: dict[str, dict[str, float]]
    sequences: tuple[str, ...]
    seqmap: str

    def to_json_dict(self) -> dict:
        """``{"protocol": "trackeval-kitti-2d", "classes": {cls: {metric: value}}}``."""
        return {"protocol": PROTOCOL, "classes": self.classes}

    def table(self) -> str:
        """Printable text table, one row per class, with the seqmap it was measured on."""
        header = f"{'class':<11}" + "".join(f"{k:>7}" for k in METRIC_KEYS)
        rows = [header]
        for cls, values in self.classes.items():
            cells = "".join(f"{values[k]:>7d}" if k in _COUNT_KEYS else f"{values[k]:>7.2f}"
                            for k in METRIC_KEYS)
            rows.append(f"{cls:<11}{cells}")
        rows.append(f"TrackEval 1.3.0 KITTI 2D protocol; seqmap {self.seqmap} "
                    f"({len(self.sequences)} sequences: {' '.join(self.sequences)})")
        return "\n".join(rows)


def parse_classes(text: str) -> tuple[str, ...]:
    """``"car,pedestrian"`` (any case) -> ``("car", "pedestrian")``; unknown -> RoadsightError."""
    names = tuple(dict.fromkeys(p.strip().lower() for p in text.split(",") if p.strip()))
    unknown = [n for n in names if n not in TRACKEVAL_CLASSES]
    if unknown or not names:
        raise RoadsightError(f"--classes: KITTI tracking evaluates {', '.join(TRACKEVAL_CLASSES)};"
                             f" got {text!r}")
    return names


def _label_dir(gt_dir: Path) -> Path:
    """Accept ``DIR/training/label_02``, ``DIR/label_02`` or the ``label_02`` folder itself."""
    root = KittiTrackingRoot(gt_dir)
    if root.label_dir.is_dir():
        return root.label_dir
    if gt_dir.is_dir():
        return gt_dir
    raise RoadsightError(f"--gt: no such folder: {gt_dir}")


def _result_dir(res_dir: Path) -> Path:
    """Accept the folder of ``SSSS.txt`` files or a TrackEval tracker folder holding ``data/``."""
    if (res_dir / "data").is_dir():
        return res_dir / "data"
    if res_dir.is_dir():
        return res_dir
    raise RoadsightError(f"--res: no such folder: {res_dir}")


def _check_inputs(labels: Path, results: Path, entries: Sequence[SeqmapEntry],
                  classes: Sequence[str]) -> None:
    """Everything TrackEval would choke on, reported our way (path:line or one line)."""
    wanted = {KITTI_TYPE[c] for c in classes}
    for entry in entries:
        if entry.start != 0:
            raise RoadsightError(f"seqmap: sequence {entry.name} starts at frame {entry.start};"
                                 " TrackEval's KITTI reader needs 0")
        gt_path, res_path = labels / f"{entry.name}.txt", results / f"{entry.name}.txt"
        if not gt_path.is_file():
            raise RoadsightError(f"--gt: no label file for sequence {entry.name}: {gt_path}")
        if not res_path.is_file():
            raise RoadsightError(f"--res: no result file for sequence {entry.name}: {res_path}"
                                 " (write an empty file for a sequence without tracks)")
        read_tracking_labels(gt_path, n_frames=entry.n_frames)
        result = read_tracking_results(res_path, n_frames=entry.n_frames)
        untracked = (result.track_id < 0) & np.isin(result.type, list(wanted))
        if untracked.any():
            raise RoadsightError(f"{res_path}: {int(untracked.sum())} rows have track id -1 — "
                                 "these are detections, not tracks (run `roadsight track run`)")


def _link(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(source.resolve(), target)


def _summarise(combined: dict) -> dict[str, float]:
    hota, clear, identity = combined["HOTA"], combined["CLEAR"], combined["Identity"]
    out: dict[str, float] = {key: float(np.mean(hota[key])) * 100.0
                             for key in ("HOTA", "DetA", "AssA", "LocA")}
    out["MOTA"] = float(clear["MOTA"]) * 100.0
    out["MOTP"] = float(clear["MOTP"]) * 100.0
    for key in _COUNT_KEYS:
        out[key] = int(clear[key])
    out["IDF1"] = float(identity["IDF1"]) * 100.0
    return {key: out[key] for key in METRIC_KEYS}


def evaluate_kitti_tracking(gt_dir: str | Path, res_dir: str | Path, seqmap: str | Path,
                            classes: Sequence[str] = TRACKEVAL_CLASSES) -> TrackingResult:
    """Score the result files in ``res_dir`` against ``gt_dir`` on the seqmap's sequences.

    ``gt_dir``: a KITTI tracking root (``DIR/training/label_02`` or ``DIR/label_02``) or the
    ``label_02`` folder itself. ``res_dir``: one 18-field ``SSSS.txt`` per seqmap sequence.
    ``seqmap``: rows ``SSSS empty 000000 NNNNNN`` (NNNNNN = frame count).
    """
    import trackeval  # heavy (scipy, matplotlib); only when we actually evaluate

    seqmap = Path(seqmap)
    classes = tuple(c.lower() for c in classes)
    if not classes or any(c not in TRACKEVAL_CLASSES for c in classes):
        raise RoadsightError(f"classes must be among {TRACKEVAL_CLASSES}, got {classes}")
    labels, results = _label_dir(Path(gt_dir)), _result_dir(Path(res_dir))
    entries = read_seqmap(seqmap)
    if not entries:
        raise RoadsightError(f"{seqmap}: the seqmap lists no sequences")
    _check_inputs(labels, results, entries, classes)

    with tempfile.TemporaryDirectory(prefix="roadsight-trackeval-") as tmp:
        gt_root, trackers = Path(tmp) / "gt", Path(tmp) / "trackers"
        for entry in entries:
            _link(labels / f"{entry.name}.txt", gt_root / "label_02" / f"{entry.name}.txt")
            _link(results / f"{entry.name}.txt", trackers / _TRACKER / "data" / f"{entry.name}.txt")
        write_seqmap(gt_root / f"evaluate_tracking.seqmap.{_SPLIT}", entries)
        eval_config = {
            "USE_PARALLEL": False, "BREAK_ON_ERROR": True, "LOG_ON_ERROR": None,
            "PRINT_RESULTS": False, "PRINT_CONFIG": False, "TIME_PROGRESS": False,
            "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False, "PLOT_CURVES": False,
        }
        dataset_config = {
            "GT_FOLDER": str(gt_root), "TRACKERS_FOLDER": str(trackers),
            "OUTPUT_FOLDER": str(Path(tmp) / "out"), "TRACKERS_TO_EVAL": [_TRACKER],
            "CLASSES_TO_EVAL": list(classes), "SPLIT_TO_EVAL": _SPLIT, "PRINT_CONFIG": False,
        }
        chatter = io.StringIO()
        try:
            with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
                evaluator = trackeval.Evaluator(eval_config)
                dataset = trackeval.datasets.Kitti2DBox(dataset_config)
                metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(),
                           trackeval.metrics.Identity()]
                output, _ = evaluator.evaluate([dataset], metrics)
        except trackeval.utils.TrackEvalException as problem:
            raise RoadsightError(f"TrackEval refused the input: {problem}") from None
    combined = output["Kitti2DBox"][_TRACKER]["COMBINED_SEQ"]
    return TrackingResult(
        classes={cls: _summarise(combined[cls]) for cls in classes},
        sequences=tuple(e.name for e in entries), seqmap=str(seqmap),
    )


def per_frame_ap(gt_dir: str | Path, det_dir: str | Path, seqmap: str | Path | None = None,
                 classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist"),
                 legacy_devkit: bool = False):
    """Per-frame KITTI object AP on tracking sequences (the document's Tables 4.1 / 4.2).

    ``gt_dir``: a tracking root; ``det_dir``: per-sequence detections ``SSSS.txt`` in the
    tracking results format (18 fields, ids -1 allowed, e.g. from ``roadsight video
    predict``); ``seqmap``: which sequences and their frame counts (default: every label
    file, lengths from the image folders). Every frame counts, with or without labels.
    Labels are converted as ``formats.kitti_tracking.CONVERSION_NOTE`` says — print it.
    Returns the object evaluator's ``KittiObjectResult``.
    """
    from roadsight.metrics.kitti_object import evaluate_arrays

    root = KittiTrackingRoot(gt_dir)
    if seqmap is not None:
        entries = read_seqmap(seqmap)
        sequences, lengths = [e.name for e in entries], {e.name: e.n_frames for e in entries}
    else:
        sequences, lengths = root.sequences(), None
    if not sequences:
        raise RoadsightError(f"{gt_dir}: no tracking sequences (label_02/SSSS.txt)")
    frames = object_frames(root, sequences, lengths)
    missing = [s for s in sequences if not (Path(det_dir) / f"{s}.txt").is_file()]
    if missing:
        raise RoadsightError(f"--det: no detection file for sequence(s) {', '.join(missing)}")
    detections = object_results(det_dir, [name for name, _ in frames])
    return evaluate_arrays([labels for _, labels in frames], detections, classes=classes,
                           legacy_devkit=legacy_devkit)
