"""Open-loop evaluation: run a model over every frame of a log, as it would drive.

Each recording is played in order from a fresh state (y_{-1} = 0), the state carried from
frame to frame and the model's own outputs fed back — never the ground truth — so the number
measures what live driving would see. Frames go through the backbone in chunks (the CNN has
no state), then the recurrent head advances one frame at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from roadsight.datasets.steering import FrameStore, smooth_labels
from roadsight.drive.models import SteeringModel, frames_to_tensor
from roadsight.formats.udacity import DrivingLog
from roadsight.metrics.steering import ErrorStats, error_stats

CHUNK = 256  # frames per backbone call: bounded memory, still batched
SMOOTH_S = 0.5  # the second MAE column: labels averaged over this centred window (seconds)


@dataclass(frozen=True)
class OpenLoopResult:
    """Per-frame predictions and the eq. 5.2-5.4 statistics of one model on one log.

    Every statistic is over the same scored rows (``rows``; all frames by default): the
    model's, always-0's and the training median's, against the labels as recorded and against
    the labels smoothed over ``SMOOTH_S`` seconds (keyboard logs are key-press spikes; the
    smoothed column asks whether the model follows the curve).
    """

    steering: ErrorStats
    throttle: ErrorStats
    zero: ErrorStats  # always predicting straight ahead, for scale
    predicted: np.ndarray  # (T, 2) steering, throttle, every frame of the log
    truth: np.ndarray  # (T, 2), throttle NaN where the data has none
    smoothed: ErrorStats  # the model against labels smoothed over SMOOTH_S
    zero_smoothed: ErrorStats
    median: ErrorStats | None = None  # always predicting the training median
    median_value: float | None = None
    rows: np.ndarray | None = None  # bool (T,): the scored rows (None: all)

    @property
    def frames(self) -> int:
        """How many frames were scored."""
        return self.steering.n

    @property
    def ratio(self) -> float:
        """MAE / always-0 MAE on the same rows (< 1: better than steering straight)."""
        return self.steering.mae / self.zero.mae if self.zero.mae else float("nan")

    def to_json_dict(self) -> dict:
        out = {"steering": self.steering.to_json_dict(), "throttle": self.throttle.to_json_dict(),
               "zero_steering": self.zero.to_json_dict(), "frames": self.frames,
               "ratio_to_zero": self.ratio, "smoothed_s": SMOOTH_S,
               "steering_smoothed": self.smoothed.to_json_dict(),
               "zero_smoothed": self.zero_smoothed.to_json_dict()}
        if self.median is not None:
            out["median_steering"] = self.median.to_json_dict()
            out["train_median"] = self.median_value
        return out


@torch.no_grad()
def predict_log(model: SteeringModel, log: DrivingLog, store: FrameStore,
                progress: bool = False) -> np.ndarray:
    """``(T, 2)`` commands for every centre frame of ``log``, recording by recording."""
    from tqdm import tqdm

    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    out = np.zeros((len(log), 2), dtype=np.float64)
    bar = tqdm(total=len(log), desc="predict", disable=not progress, leave=False)
    for rows in log.recordings():
        model.reset()
        for a in range(rows.start, rows.stop, CHUNK):
            b = min(a + CHUNK, rows.stop)
            frames = frames_to_tensor(store.many(log.center[a:b])).to(device)
            feats = model.live_features(frames)
            out[a:b] = model.step_features(feats).cpu().double().numpy()
            bar.update(b - a)
    bar.close()
    model.reset()
    model.train(was_training)
    return out


def score(predicted: np.ndarray, log: DrivingLog, rows: np.ndarray | None = None,
          train_median: float | None = None) -> OpenLoopResult:
    """Score ``(T, 2)`` predictions of every frame of ``log`` on ``rows`` (all by default);
    the baselines are scored on exactly the same rows."""
    unit = log.steering_unit
    keep = np.ones(len(log), dtype=bool) if rows is None else np.asarray(rows, dtype=bool)
    keep = keep & np.isfinite(log.steering)
    smooth = smooth_labels(log, SMOOTH_S)
    zeros = np.zeros(len(log))
    median = None
    if train_median is not None:
        median = error_stats(np.full(len(log), train_median), log.steering, unit, keep)
    return OpenLoopResult(
        steering=error_stats(predicted[:, 0], log.steering, unit, keep),
        throttle=error_stats(predicted[:, 1], log.throttle, "throttle [0, 1]",
                             mask=keep & np.isfinite(log.throttle)),
        zero=error_stats(zeros, log.steering, unit, keep),
        predicted=predicted,
        truth=np.stack([log.steering, log.throttle], axis=1),
        smoothed=error_stats(predicted[:, 0], smooth, unit, keep),
        zero_smoothed=error_stats(zeros, smooth, unit, keep),
        median=median, median_value=train_median, rows=None if rows is None else keep)


def evaluate_open_loop(model: SteeringModel, log: DrivingLog, store: FrameStore,
                       progress: bool = False, rows: np.ndarray | None = None,
                       train_median: float | None = None) -> OpenLoopResult:
    """Predict every frame of ``log`` (in order, own outputs fed back) and score steering and
    throttle (in the log's units) on ``rows``, next to the baselines on the same rows."""
    return score(predict_log(model, log, store, progress), log, rows, train_median)
