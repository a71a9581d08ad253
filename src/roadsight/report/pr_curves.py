"""Precision-recall curves of a KITTI 2D evaluation: one PNG per class, three difficulties.

matplotlib is imported only here, when plots are asked for, so ``roadsight eval`` stays quick
to start. The curve is the devkit's own: interpolated precision at the 41 nominal recall
points i / 40 (what ``evaluate_object.cpp`` writes to its plot files).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from roadsight.core.atomic import atomic_write_bytes

if TYPE_CHECKING:
    from roadsight.metrics.kitti_object import KittiObjectResult

_STYLE = {"easy": "tab:green", "moderate": "tab:blue", "hard": "tab:red"}


def write_pr_curves(result: KittiObjectResult, out_dir: str | Path) -> list[Path]:
    """Write ``<out_dir>/pr_<class>.png`` for every evaluated class; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recall = np.arange(41) / 40.0
    paths = []
    for name, cells in result.classes.items():
        figure = Figure(figsize=(5.0, 4.0), dpi=100)
        axes = figure.add_subplot()
        for difficulty, cell in cells.items():
            axes.plot(recall, cell.precision, color=_STYLE[difficulty], drawstyle="steps-post",
                      label=f"{difficulty} (AP|R40 {cell.ap_r40:.2f}, n_gt {cell.n_gt})")
        axes.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="recall (devkit's 41 points)",
                 ylabel="interpolated precision", title=f"{name}, {result.protocol}")
        axes.grid(alpha=0.3)
        axes.legend(loc="lower left", fontsize=8)
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png")
        path = out / f"pr_{name.lower()}.png"
        atomic_write_bytes(path, buffer.getvalue())
        paths.append(path)
    return paths
