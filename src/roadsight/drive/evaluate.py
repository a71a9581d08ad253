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

from roadsight.datasets.steering import FrameStore
from roadsight.drive.models import SteeringModel, frames_to_tensor
from roadsight.formats.udacity import DrivingLog
from roadsight.metrics.steering import ErrorStats, error_stats, zero_baseline

CHUNK = 256  # frames per backbone call: bounded memory, still batched


@dataclass(frozen=True)
class OpenLoopResult:
    """Per-frame predictions and the eq. 5.2-5.4 statistics of one model on one log."""

    steering: ErrorStats
    throttle: ErrorStats
    zero: ErrorStats  # always predicting straight ahead, for scale
    predicted: np.ndarray  # (T, 2) steering, throttle
    truth: np.ndarray  # (T, 2), throttle NaN where the data has none

    @property
    def frames(self) -> int:
        return len(self.predicted)

    def to_json_dict(self) -> dict:
        return {"steering": self.steering.to_json_dict(), "throttle": self.throttle.to_json_dict(),
                "zero_steering": self.zero.to_json_dict(), "frames": self.frames}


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


def evaluate_open_loop(model: SteeringModel, log: DrivingLog, store: FrameStore,
                       progress: bool = False) -> OpenLoopResult:
    """Predict every frame of ``log`` and score steering and throttle (in the log's units)."""
    predicted = predict_log(model, log, store, progress)
    truth = np.stack([log.steering, log.throttle], axis=1)
    unit = log.steering_unit
    return OpenLoopResult(
        steering=error_stats(predicted[:, 0], log.steering, unit),
        throttle=error_stats(predicted[:, 1], log.throttle, "throttle [0, 1]",
                             mask=np.isfinite(log.throttle)),
        zero=zero_baseline(log.steering, unit),
        predicted=predicted,
        truth=truth,
    )
