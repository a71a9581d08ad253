"""The closed-form block filters are the textbook matrix Kalman filters of SORT and ByteTrack."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.track.kalman import SortMotion, XyahMotion


def _full(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 8) / (T, 3, 4) block storage -> (T, 8) mean and (T, 8, 8) covariance."""
    n = len(mean)
    full = np.zeros((n, 8, 8))
    i = np.arange(4)
    full[:, i, i] = cov[:, 0]
    full[:, i, i + 4] = full[:, i + 4, i] = cov[:, 1]
    full[:, i + 4, i + 4] = cov[:, 2]
    return mean, full


def _matrix_step(mean, cov, box, transition, process_noise, measure, measurement_noise):
    """x = F x, P = F P F^T + Q; then S = H P H^T + R, K = P H^T S^-1, x += K(z - Hx)."""
    mean, cov = mean @ transition.T, transition @ cov @ transition.T + process_noise
    observation = np.eye(4, 8)
    innovation_cov = observation @ cov @ observation.T + measurement_noise(mean)
    gain = cov @ observation.T @ np.linalg.inv(innovation_cov)
    mean = mean + np.einsum("tnm,tm->tn", gain, measure(box) - mean @ observation.T)
    return mean, cov - gain @ observation @ cov


def _sort_matrices():
    transition = np.eye(8)
    transition[[0, 1, 2], [4, 5, 6]] = 1.0
    process_noise = np.diag([1.0, 1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-4, 0.0])
    return transition, (lambda mean: process_noise), (lambda mean: np.diag([1.0, 1, 10, 10]))


def _xyah_matrices():
    transition = np.eye(8)
    transition[np.arange(4), np.arange(4) + 4] = 1.0

    def process_noise(mean):
        h = mean[:, 3]
        std = np.stack([h / 20, h / 20, np.full_like(h, 1e-2), h / 20,
                        h / 160, h / 160, np.full_like(h, 1e-5), h / 160], axis=1)
        return np.einsum("ti,ij->tij", std**2, np.eye(8))

    def measurement_noise(mean):
        h = mean[:, 3]
        variance = np.stack([(h / 20) ** 2, (h / 20) ** 2, np.full_like(h, 1e-2), (h / 20) ** 2],
                            axis=1)
        return np.einsum("ti,ij->tij", variance, np.eye(4))

    return transition, process_noise, measurement_noise


@pytest.mark.parametrize(("motion", "matrices"), [(SortMotion(), _sort_matrices),
                                                  (XyahMotion(), _xyah_matrices)])
def test_block_filter_equals_the_matrix_filter(motion, matrices) -> None:
    rng = np.random.default_rng(3)
    start = rng.uniform([0, 100, 0, 0], [900, 200, 0, 0], (5, 4))
    start[:, 2:] = start[:, :2] + rng.uniform(20, 120, (5, 2))
    mean, cov = motion.initiate(start)
    full_mean, full_cov = _full(mean, cov)
    transition, process_noise, measurement_noise = matrices()
    for t in range(1, 12):
        box = start + t * np.asarray([6.0, 1.0, 7.0, 2.0]) + rng.normal(0, 2, start.shape)
        predicted = motion.predict(mean, cov)
        full_predicted = (full_mean @ transition.T,
                          transition @ full_cov @ transition.T + process_noise(full_mean))
        np.testing.assert_allclose(_full(*predicted)[1], full_predicted[1], rtol=1e-9, atol=1e-9)
        mean, cov = motion.update(*predicted, box)
        full_mean, full_cov = _matrix_step(full_mean, full_cov, box, transition,
                                           process_noise(full_mean), motion.to_measurement,
                                           measurement_noise)
        np.testing.assert_allclose(mean, full_mean, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(_full(mean, cov)[1], full_cov, rtol=1e-9, atol=1e-9)
