"""Constant-velocity Kalman filters on box state, batched over tracks (numpy float64).

Two state spaces, one per tracker family, because the baselines define them so:

- ``SortMotion`` (Bewley et al., SORT 2016): x = (u, v, s, r, u', v', s') with centre (u, v),
  area s and aspect r = w / h; the aspect has no velocity. Noise matrices are SORT's constants.
- ``XyahMotion`` (ByteTrack / DeepSORT): x = (cx, cy, a, h, cx', cy', a', h') with aspect
  a = w / h; process and measurement noise scale with the box height, so a near, big object
  may move more pixels per frame than a far, small one.

Every operation works on a stack of T tracks at once — (T, n) means, (T, n, n) covariances —
so one frame of 20-40 tracks costs a handful of numpy calls instead of a Python loop per track
(the speed target is thousands of frames per second on one core).
"""

from __future__ import annotations

import numpy as np

_DIAG4, _DIAG8 = np.arange(4), np.arange(8)


def _constant_velocity(n_pos: int, n_vel: int) -> np.ndarray:
    """Transition F: the first ``n_vel`` position entries move by their velocity each frame."""
    n = n_pos + n_vel
    transition = np.eye(n)
    transition[np.arange(n_vel), n_pos + np.arange(n_vel)] = 1.0
    return transition


def kalman_predict(mean: np.ndarray, cov: np.ndarray, transition: np.ndarray,
                   process_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x <- F x, P <- F P F^T + Q for (T, n) means and (T, n, n) covariances."""
    mean = mean @ transition.T
    cov = transition @ cov @ transition.T + process_noise
    return mean, cov


def kalman_update(mean: np.ndarray, cov: np.ndarray, measurement: np.ndarray,
                  observation: np.ndarray, measurement_noise: np.ndarray,
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Standard update with measurements z (T, m) through H (m, n) with noise R (T|1, m, m)."""
    projected = mean @ observation.T                                   # (T, m)
    innovation_cov = observation @ cov @ observation.T + measurement_noise  # (T, m, m)
    cross = cov @ observation.T                                        # (T, n, m)
    gain = cross @ np.linalg.inv(innovation_cov)                       # (T, n, m)
    mean = mean + np.einsum("tnm,tm->tn", gain, measurement - projected)
    cov = cov - gain @ observation @ cov
    return mean, cov


class SortMotion:
    """SORT's filter: state (u, v, s, r, u', v', s'), measurement (u, v, s, r)."""

    dim = 7
    transition = _constant_velocity(4, 3)
    observation = np.eye(4, 7)
    measurement_noise = np.diag([1.0, 1.0, 10.0, 10.0])[None]
    process_noise = np.diag([1.0, 1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-4])[None]
    # Unobserved velocities start very uncertain (SORT: P[4:, 4:] *= 1000, then P *= 10).
    initial_cov = np.diag([10.0, 10.0, 10.0, 10.0, 1e4, 1e4, 1e4])

    @staticmethod
    def to_measurement(boxes: np.ndarray) -> np.ndarray:
        w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
        return np.stack([boxes[:, 0] + w / 2, boxes[:, 1] + h / 2, w * h,
                         w / np.maximum(h, 1e-6)], axis=1)

    @staticmethod
    def to_boxes(mean: np.ndarray) -> np.ndarray:
        area = np.maximum(mean[:, 2], 1e-6)
        w = np.sqrt(area * np.maximum(mean[:, 3], 1e-6))
        h = area / w
        return np.stack([mean[:, 0] - w / 2, mean[:, 1] - h / 2,
                         mean[:, 0] + w / 2, mean[:, 1] + h / 2], axis=1)

    def initiate(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean = np.zeros((len(boxes), self.dim))
        mean[:, :4] = self.to_measurement(boxes)
        return mean, np.repeat(self.initial_cov[None], len(boxes), axis=0)

    def predict(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean = mean.copy()
        # SORT: an area that would shrink below zero stops shrinking instead.
        shrinking = mean[:, 2] + mean[:, 6] <= 0
        mean[shrinking, 6] = 0.0
        return kalman_predict(mean, cov, self.transition, self.process_noise)

    def update(self, mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray]:
        return kalman_update(mean, cov, self.to_measurement(boxes), self.observation,
                             self.measurement_noise)


class XyahMotion:
    """ByteTrack's filter: state (cx, cy, a, h, velocities), noise proportional to height."""

    dim = 8
    transition = _constant_velocity(4, 4)
    observation = np.eye(4, 8)
    position_weight = 1.0 / 20
    velocity_weight = 1.0 / 160

    @staticmethod
    def to_measurement(boxes: np.ndarray) -> np.ndarray:
        w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
        return np.stack([boxes[:, 0] + w / 2, boxes[:, 1] + h / 2,
                         w / np.maximum(h, 1e-6), h], axis=1)

    @staticmethod
    def to_boxes(mean: np.ndarray) -> np.ndarray:
        h = np.maximum(mean[:, 3], 1e-6)
        w = mean[:, 2] * h
        return np.stack([mean[:, 0] - w / 2, mean[:, 1] - h / 2,
                         mean[:, 0] + w / 2, mean[:, 1] + h / 2], axis=1)

    def _noise(self, height: np.ndarray, pos: float, aspect: float, vel: float,
               aspect_vel: float) -> np.ndarray:
        """Diagonal covariance (T, 8, 8): position/velocity std proportional to the height."""
        h = np.maximum(height, 1e-6)
        variance = np.empty((len(h), 8))
        variance[:, [0, 1, 3]] = ((pos * h) ** 2)[:, None]
        variance[:, 2] = aspect**2
        variance[:, [4, 5, 7]] = ((vel * h) ** 2)[:, None]
        variance[:, 6] = aspect_vel**2
        noise = np.zeros((len(h), 8, 8))
        noise[:, _DIAG8, _DIAG8] = variance
        return noise

    def initiate(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        measurement = self.to_measurement(boxes)
        mean = np.concatenate([measurement, np.zeros_like(measurement)], axis=1)
        return mean, self._noise(measurement[:, 3], 2 * self.position_weight, 1e-2,
                                 10 * self.velocity_weight, 1e-5)

    def predict(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        noise = self._noise(mean[:, 3], self.position_weight, 1e-2, self.velocity_weight, 1e-5)
        return kalman_predict(mean, cov, self.transition, noise)

    def update(self, mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray]:
        h = np.maximum(mean[:, 3], 1e-6)
        noise = np.zeros((len(h), 4, 4))
        noise[:, _DIAG4, _DIAG4] = ((self.position_weight * h) ** 2)[:, None]
        noise[:, 2, 2] = 1e-2
        return kalman_update(mean, cov, self.to_measurement(boxes), self.observation, noise)
