"""Open-loop steering metrics (section 5.4.1), numpy float64 only.

With e_i = prediction_i - truth_i over n frames:
- MAE  = (1/n) sum |e_i|                       (eq. 5.2)
- mean = (1/n) sum e_i                         (eq. 5.3)
- Std  = sqrt((1/n) sum (e_i - mean)^2)        (eq. 5.4: population std of the error)
- RMSE = sqrt((1/n) sum e_i^2)                 (Udacity challenge 2's metric)
The document calls its unit radians; the simulator logs steering normalized to [-1, 1]
(x25 deg = wheel angle), so every result carries the unit of the data it was computed on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ErrorStats:
    """MAE / Std / RMSE / mean error of one command, in ``unit``."""

    mae: float
    std: float
    rmse: float
    mean_error: float
    n: int
    unit: str

    def to_json_dict(self) -> dict[str, float | int | str]:
        return {"mae": self.mae, "std": self.std, "rmse": self.rmse,
                "mean_error": self.mean_error, "n": self.n, "unit": self.unit}


def error_stats(predicted: np.ndarray, truth: np.ndarray, unit: str,
                mask: np.ndarray | None = None) -> ErrorStats:
    """Eqs. 5.2-5.4 (and RMSE) over the frames where ``mask`` is true (all by default)."""
    pred = np.asarray(predicted, dtype=np.float64).ravel()
    true = np.asarray(truth, dtype=np.float64).ravel()
    if pred.shape != true.shape:
        raise ValueError(f"predicted {pred.shape} and truth {true.shape} differ in length")
    if mask is not None:
        keep = np.asarray(mask, dtype=bool).ravel()
        pred, true = pred[keep], true[keep]
    if len(pred) == 0:
        nan = float("nan")
        return ErrorStats(nan, nan, nan, nan, 0, unit)
    error = pred - true
    mean = float(error.mean())
    return ErrorStats(
        mae=float(np.abs(error).mean()),
        std=float(np.sqrt(((error - mean) ** 2).mean())),
        rmse=float(np.sqrt((error ** 2).mean())),
        mean_error=mean,
        n=len(error),
        unit=unit,
    )


def zero_baseline(truth: np.ndarray, unit: str) -> ErrorStats:
    """The scores of always predicting 0 (straight ahead): the floor a model must beat."""
    true = np.asarray(truth, dtype=np.float64)
    return error_stats(np.zeros_like(true), true, unit)


def smoothness(commands: np.ndarray) -> float:
    """Std of the step-to-step change of a command sequence (closed-loop jerkiness)."""
    c = np.asarray(commands, dtype=np.float64).ravel()
    return float(np.diff(c).std()) if len(c) >= 2 else 0.0
