"""How well could *any* model do on a steering log, if it knew the true recent steering?

Keyboard-driven Udacity recordings (like ``shared/data/udacity_sim/lake``) are mostly exact
zeros with short ramps (-0.25, -0.5, -0.75, ...) while a key is held. When the driver presses a
key is not visible in the image, so the MAE a model can reach is bounded. This script computes a
generous bound: the conditional median of steering given the true previous ``k`` values (the
MAE-optimal predictor of that information), fitted on the *whole* log, test rows included, and
scored on the last ``--test-share`` of it. A model that sees only frames and its own previous
outputs has less information than this oracle, so it cannot beat it by much.

Usage: python scripts/steering_history_bound.py LOG_DIR_OR_CSV [--test-share 0.2]
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

from roadsight.datasets.steering import time_split
from roadsight.formats.udacity import read_steering_log


def history_oracle_ratio(steering: np.ndarray, history: int, test_start: int) -> float:
    """MAE of the in-sample conditional-median predictor over MAE of always predicting 0."""
    keys = [tuple(np.round(steering[t - history:t], 3)) for t in range(history, len(steering))]
    targets = steering[history:]
    groups: dict[tuple, list[float]] = defaultdict(list)
    for key, value in zip(keys, targets, strict=True):
        groups[key].append(value)
    median = {key: float(np.median(values)) for key, values in groups.items()}
    prediction = np.array([median[key] for key in keys])
    test = slice(test_start - history, None)
    return float(np.abs(targets[test] - prediction[test]).mean()
                 / np.abs(targets[test]).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("log", help="driving_log.csv, or the folder holding it")
    parser.add_argument("--test-share", type=float, default=0.2,
                        help="last share of rows scored (default 0.2: the 80/20 split)")
    args = parser.parse_args()
    log = read_steering_log(args.log, skip_missing=True)
    steering = log.steering.astype(np.float64)
    test_start = len(steering) - len(time_split(log, test=args.test_share)[2])  # drive compare's
    test = steering[test_start:]
    print(f"{len(steering)} rows, {np.mean(steering == 0):.1%} exactly 0; test rows "
          f"{len(test)}, always-0 MAE {np.abs(test).mean():.4f}")
    for history in (1, 2, 3):
        ratio = history_oracle_ratio(steering, history, test_start)
        print(f"oracle knowing the true last {history} value(s): MAE = {ratio:.3f} x always-0")


if __name__ == "__main__":
    main()
