"""What the KITTI 2D evaluation returns: per class and difficulty APs, curves and counts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roadsight.metrics.kitti_object_rules import DIFFICULTIES

PROTOCOL = "kitti-2d-2019"
LEGACY_PROTOCOL = "kitti-2d-pre2017"


@dataclass(frozen=True)
class CellResult:
    """One class x difficulty of the devkit's 2D evaluation.

    ``precision`` is the devkit's interpolated 41-vector (entry i belongs to the i-th score
    threshold, nominally recall i/40); ``recall`` is the recall actually reached at that
    threshold, TP / (TP + FN) (0 past the last threshold). The counts are taken at the score
    threshold with the best F1; a cell without any true positive reports them with every
    detection kept (``score_threshold`` None).
    """

    ap_r40: float
    ap_r11: float
    precision: np.ndarray  # (41,)
    recall: np.ndarray  # (41,)
    thresholds: np.ndarray  # (<= 41,) descending score thresholds
    n_gt: int
    tp: int
    fp: int
    fn: int
    score_threshold: float | None


def _json_float(value: float) -> float | None:
    # The devkit can produce NaN (a threshold with no TP and no FP); JSON has no NaN.
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class KittiObjectResult:
    """Result of one evaluation run.

    ``classes`` holds only the classes the devkit evaluated (at least one detection of the
    class with x1 >= 0); ``requested`` are those asked for, and the mAPs average all their
    3 difficulties each, a class not evaluated counting 0.
    """

    classes: dict[str, dict[str, CellResult]]
    requested: tuple[str, ...]
    n_frames: int
    legacy_devkit: bool = False

    @property
    def not_evaluated(self) -> tuple[str, ...]:
        return tuple(c for c in self.requested if c not in self.classes)

    @property
    def protocol(self) -> str:
        return LEGACY_PROTOCOL if self.legacy_devkit else PROTOCOL

    def _mean(self, attr: str) -> float:
        cells = [getattr(self.classes[c][d], attr) if c in self.classes else 0.0
                 for c in self.requested for d in DIFFICULTIES]
        return float(np.mean(cells)) if cells else 0.0

    @property
    def map_r40(self) -> float:
        return self._mean("ap_r40")

    @property
    def map_r11(self) -> float:
        return self._mean("ap_r11")

    def to_json_dict(self) -> dict:
        """The JSON shape later tooling parses (AP in percent; unevaluated classes absent)."""
        classes = {
            name: {
                d: {
                    "ap_r40": _json_float(cell.ap_r40),
                    "ap_r11": _json_float(cell.ap_r11),
                    "precision": [_json_float(x) for x in cell.precision],
                    "recall": [_json_float(x) for x in cell.recall],
                    "n_gt": cell.n_gt,
                }
                for d, cell in cells.items()
            }
            for name, cells in self.classes.items()
        }
        return {"protocol": self.protocol, "classes": classes,
                "map_r40": _json_float(self.map_r40), "map_r11": _json_float(self.map_r11)}

    def table(self) -> str:
        """Printable table: class x Easy / Moderate / Hard for both AP kinds, then mAP."""
        rules = ("pre-2017 devkit rules (--legacy-devkit, as in SqueezeDet's published numbers)"
                 if self.legacy_devkit else "devkit rules since 2017")
        head = (f"{'class':<12}{'AP|R40  Easy':>14}{'Mod':>8}{'Hard':>8}"
                f"{'AP|R11  Easy':>16}{'Mod':>8}{'Hard':>8}{'GT Mod':>9}{'TP':>7}{'FP':>7}")
        lines = [f"KITTI 2D object evaluation, {self.n_frames} frames, {rules}",
                 "AP|R40 is KITTI's official metric (since Oct 2019); AP|R11 is the older "
                 "11-point AP. Ranking uses Moderate.", head, "-" * len(head)]
        for name in self.requested:
            if name not in self.classes:
                lines.append(f"{name:<12}{'not evaluated (counts 0 in mAP)':>44}")
                continue
            cells = [self.classes[name][d] for d in DIFFICULTIES]
            mod = cells[1]
            lines.append(
                f"{name:<12}{cells[0].ap_r40:>14.2f}{cells[1].ap_r40:>8.2f}{cells[2].ap_r40:>8.2f}"
                f"{cells[0].ap_r11:>16.2f}{cells[1].ap_r11:>8.2f}{cells[2].ap_r11:>8.2f}"
                f"{mod.n_gt:>9d}{mod.tp:>7d}{mod.fp:>7d}")
        n_cells = 3 * len(self.requested)
        lines.append("-" * len(head))
        lines.append(f"mAP over {n_cells} class x difficulty cells: AP|R40 {self.map_r40:.2f}"
                     f"   AP|R11 {self.map_r11:.2f}")
        if self.not_evaluated:
            lines.append("not evaluated (no detection of the class with x1 >= 0), counted as 0 "
                         f"in mAP: {', '.join(self.not_evaluated)}")
        return "\n".join(lines)
