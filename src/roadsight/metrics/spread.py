"""Mean and spread of one number over several runs (seeds, folds): one rule for every table."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def mean_std(values: Sequence[float], ddof: int = 1) -> tuple[float, float]:
    """Mean and standard deviation of ``values``; the spread of a single run is 0.

    ``ddof=1`` (sample std) for seeds and folds drawn from a larger population, as the
    seed tables report; ``ddof=0`` where a table has always reported the population std.
    """
    data = np.asarray(values, dtype=np.float64)
    return float(data.mean()), float(data.std(ddof=ddof)) if len(data) > 1 else 0.0
