"""Eqs. 5.2-5.4 and RMSE, checked against numbers worked out by hand."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from roadsight.metrics.steering import error_stats, smoothness, zero_baseline


def test_mae_std_rmse_by_hand() -> None:
    # errors: 0.1, -0.3, 0.2, 0.0 -> MAE 0.15, mean 0.0, Std sqrt(0.14/4), RMSE the same
    stats = error_stats([0.1, -0.1, 0.5, 0.0], [0.0, 0.2, 0.3, 0.0], unit="rad")
    assert stats.mae == pytest.approx(0.15)
    assert stats.mean_error == pytest.approx(0.0)
    assert stats.std == pytest.approx(np.sqrt(0.035))
    assert stats.rmse == pytest.approx(np.sqrt(0.035))
    assert stats.n == 4 and stats.unit == "rad"


def test_std_removes_a_constant_bias_but_mae_and_rmse_do_not() -> None:
    stats = error_stats([1.5, 2.5, 3.5], [1.0, 2.0, 3.0], unit="u")
    assert stats.mae == pytest.approx(0.5) and stats.rmse == pytest.approx(0.5)
    assert stats.std == pytest.approx(0.0) and stats.mean_error == pytest.approx(0.5)


def test_mask_and_empty_and_zero_baseline() -> None:
    stats = error_stats([1.0, 9.0], [0.0, 0.0], unit="u", mask=[True, False])
    assert stats.mae == 1.0 and stats.n == 1
    assert np.isnan(error_stats([], [], unit="u").mae)
    assert zero_baseline([0.5, -0.5, 0.0, 1.0], "u").mae == pytest.approx(0.5)
    with pytest.raises(ValueError):
        error_stats([1.0], [1.0, 2.0], unit="u")


def test_smoothness_is_std_of_step_changes() -> None:
    assert smoothness([0.0, 1.0, 0.0, 1.0, 0.0]) == pytest.approx(1.0)
    assert smoothness([0.2, 0.4, 0.6, 0.8]) == pytest.approx(0.0)


def test_metrics_do_not_import_torch() -> None:
    code = "import sys, roadsight.metrics.steering; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
