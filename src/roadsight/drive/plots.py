"""Figures of chapter 5: predicted vs true steering over time (Fig. 5.12) and the steering
histogram before / after augmentation (Fig. 5.9). matplotlib with the Agg backend."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_bytes
from roadsight.drive.evaluate import OpenLoopResult


def _save(figure, path: str | Path) -> None:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())


def plot_steering_over_time(path: str | Path, result: OpenLoopResult, title: str = "") -> None:
    """Ground truth and prediction per frame, with the MAE in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(10, 3.2))
    frames = np.arange(len(result.predicted))
    axis.plot(frames, result.truth[:, 0], lw=0.8, color="0.4", label="ground truth")
    axis.plot(frames, result.predicted[:, 0], lw=1.0, color="tab:red",
              label=f"predicted (MAE {result.steering.mae:.3f})")
    axis.set_xlabel("frame")
    axis.set_ylabel(f"steering ({result.steering.unit})")
    axis.set_title(title)
    axis.legend(loc="upper right", fontsize=8)
    _save(figure, path)
    plt.close(figure)


def plot_steering_histograms(path: str | Path, before: np.ndarray, after: np.ndarray,
                             unit: str) -> None:
    """Fig. 5.9: the recorded centre-camera labels, and the labels the model trains on."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=False)
    bins = np.linspace(-1.25, 1.25, 51)
    for axis, values, name in ((axes[0], before, "(a) recorded"),
                               (axes[1], after, "(b) after augmentation")):
        axis.hist(np.ravel(values), bins=bins, color="tab:blue")
        axis.set_title(name)
        axis.set_xlabel(f"steering ({unit})")
    _save(figure, path)
    plt.close(figure)
