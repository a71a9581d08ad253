"""Constant-velocity Kalman filters on box state, batched over tracks (numpy float64).

Two state spaces, one per tracker family, because the baselines define them so:

- ``SortMotion`` (Bewley et al., SORT 2016): x = (u, v, s, r, u', v', s') with centre (u, v),
  area s and aspect r = w / h; the aspect has no velocity. Noise matrices are SORT's constants.
- ``XyahMotion`` (ByteTrack / DeepSORT): x = (cx, cy, a, h, cx', cy', a', h') with aspect
  a = w / h; process and measurement noise scale with the box height, so a near, big object
  may move more pixels per frame than a far, small one.

Why no matrices: in both filters the transition only couples a coordinate with its own
velocity, the initial covariance, the process noise Q and the measurement noise R are
diagonal, and the measurement is the four positions (H = [I 0]). The covariance therefore
stays block-diagonal — four independent 2x2 blocks (position, velocity) — and the filter is
four scalar constant-velocity filters per track. We store each block's three distinct entries
and write predict / update in closed form: the same filter, no 8x8 products, no 4x4
inversions (the innovation covariance is diagonal), and every operation is elementwise over
all tracks at once. One frame of 20-40 tracks thus costs a few dozen numpy calls, which is
what the speed target (thousands of frames per second on one core) needs.

Layout for T tracks: ``mean`` (T, 8) = four positions then four velocities; ``cov`` (T, 3, 4)
= per coordinate [var(position), cov(position, velocity), var(velocity)], so predicting P is
one (3, 3) matrix product over all tracks. SORT's aspect has no velocity: its slot starts and
stays exactly zero (zero variance, zero noise, hence zero gain).
"""

from __future__ import annotations

import numpy as np

POSITION_VAR, CROSS_COV, VELOCITY_VAR = 0, 1, 2


# F P F^T for one block [[p_pp, p_pv], [p_pv, p_vv]] with F = [[1, 1], [0, 1]], acting on the
# stored entries (p_pp, p_pv, p_vv): p_pp + 2 p_pv + p_vv, p_pv + p_vv, p_vv.
_BLOCK_TRANSITION = np.asarray([[1.0, 2.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])


def kalman_predict(mean: np.ndarray, cov: np.ndarray, noise: np.ndarray,
                   ) -> tuple[np.ndarray, np.ndarray]:
    """x <- F x, P <- F P F^T + Q for every block, F = [[1, 1], [0, 1]] (one frame).

    ``noise`` (3, 4) or (T, 3, 4): Q in the covariance layout (its middle row is zero).
    """
    mean = mean.copy()
    mean[:, :4] += mean[:, 4:]
    return mean, _BLOCK_TRANSITION @ cov + noise


def kalman_update(mean: np.ndarray, cov: np.ndarray, measurement: np.ndarray,
                  measurement_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Update with the positions z (T, 4) measured with noise r (4,) or (T, 4).

    Per block: S = p_pp + r, K = (p_pp, p_pv) / S, x += K (z - x_pos), P -= K H P, which
    leaves p_pp r / S, p_pv r / S and p_vv - p_pv^2 / S.
    """
    inv_s = 1.0 / (cov[:, POSITION_VAR] + measurement_noise)
    gain = cov[:, :2] * inv_s[:, None]                  # (T, 2, 4): position, velocity gain
    innovation = measurement - mean[:, :4]
    mean = mean + (gain * innovation[:, None]).reshape(-1, 8)
    new_cov = np.empty_like(cov)
    new_cov[:, :2] = cov[:, :2] * (measurement_noise * inv_s)[:, None]
    new_cov[:, VELOCITY_VAR] = cov[:, VELOCITY_VAR] - gain[:, 1] * cov[:, CROSS_COV]
    return mean, new_cov


def _block_cov(variance: np.ndarray) -> np.ndarray:
    """(T, 3, 4) covariance layout from (T|1, 2, 4) position / velocity variances."""
    cov = np.zeros((len(variance), 3, 4))
    cov[:, 0::2] = variance
    return cov


def _centre_size(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, 2) centres, (T,) widths and (T,) heights of x1 y1 x2 y2 boxes."""
    size = boxes[:, 2:] - boxes[:, :2]
    return boxes[:, :2] + size / 2, size[:, 0], size[:, 1]


def _corners(center: np.ndarray, width: np.ndarray, height: np.ndarray) -> np.ndarray:
    """x1 y1 x2 y2 boxes from (T, 2) centres and (T,) sizes."""
    half = np.empty_like(center)
    half[:, 0], half[:, 1] = width, height
    half /= 2
    return np.concatenate([center - half, center + half], axis=1)


class SortMotion:
    """SORT's filter: state (u, v, s, r, u', v', s'), measurement (u, v, s, r)."""

    dim = 8   # seven states plus the aspect's velocity slot, which stays zero (see below)
    measurement_noise = np.asarray([1.0, 1.0, 10.0, 10.0])
    # Q: positions 1, velocities 1e-2 (u', v') and 1e-4 (s').
    process_noise = _block_cov(np.asarray([[[1.0, 1.0, 1.0, 1.0], [1e-2, 1e-2, 1e-4, 0.0]]]))[0]
    # Unobserved velocities start very uncertain (SORT: P[4:, 4:] *= 1000, then P *= 10).
    initial_variance = np.asarray([[10.0, 10.0, 10.0, 10.0], [1e4, 1e4, 1e4, 0.0]])

    @staticmethod
    def to_measurement(boxes: np.ndarray) -> np.ndarray:
        centre, w, h = _centre_size(boxes)
        measurement = np.empty((len(boxes), 4))
        measurement[:, :2] = centre
        measurement[:, 2] = w * h
        measurement[:, 3] = w / np.maximum(h, 1e-6)
        return measurement

    @staticmethod
    def to_boxes(mean: np.ndarray) -> np.ndarray:
        area = np.maximum(mean[:, 2], 1e-6)
        w = np.sqrt(area * np.maximum(mean[:, 3], 1e-6))
        return _corners(mean[:, :2], w, area / w)

    def initiate(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean = np.zeros((len(boxes), self.dim))
        mean[:, :4] = self.to_measurement(boxes)
        # The aspect's velocity starts at zero with zero variance and gets no process noise:
        # its gain p_pv / S is then zero forever, so it stays exactly zero, as if absent.
        return mean, _block_cov(np.broadcast_to(self.initial_variance, (len(boxes), 2, 4)))

    def predict(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # SORT: an area that would shrink below zero stops shrinking instead.
        shrinking = mean[:, 2] + mean[:, 6] <= 0
        if shrinking.any():
            mean = mean.copy()
            mean[shrinking, 6] = 0.0
        return kalman_predict(mean, cov, self.process_noise)

    def update(self, mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray]:
        return kalman_update(mean, cov, self.to_measurement(boxes), self.measurement_noise)


class XyahMotion:
    """ByteTrack's filter: state (cx, cy, a, h, velocities), noise proportional to height.

    Standard deviations are a weight times the box height for cx, cy, h (and their
    velocities) and constants for the aspect a (and its velocity), as in ByteTrack.
    """

    dim = 8
    position_weight = 1.0 / 20
    velocity_weight = 1.0 / 160

    def __init__(self) -> None:
        pw, vw = self.position_weight, self.velocity_weight
        # std = height * weight + constant, in the covariance layout (rows: position,
        # cross term (no noise), velocity).
        self._process_weight = np.asarray([[pw, pw, 0.0, pw], [0.0] * 4, [vw, vw, 0.0, vw]])
        self._process_constant = np.asarray([[0.0, 0.0, 1e-2, 0.0], [0.0] * 4,
                                             [0.0, 0.0, 1e-5, 0.0]])
        self._measurement_weight = np.asarray([pw, pw, 0.0, pw])
        # The aspect's measurement variance is ByteTrack's 1e-2 itself (not squared).
        self._measurement_aspect = np.asarray([0.0, 0.0, 1e-2, 0.0])
        self._initial_weight = np.asarray([[2 * pw, 2 * pw, 0.0, 2 * pw], [0.0] * 4,
                                           [10 * vw, 10 * vw, 0.0, 10 * vw]])

    @staticmethod
    def to_measurement(boxes: np.ndarray) -> np.ndarray:
        centre, w, h = _centre_size(boxes)
        measurement = np.empty((len(boxes), 4))
        measurement[:, :2] = centre
        measurement[:, 2] = w / np.maximum(h, 1e-6)
        measurement[:, 3] = h
        return measurement

    @staticmethod
    def to_boxes(mean: np.ndarray) -> np.ndarray:
        h = np.maximum(mean[:, 3], 1e-6)
        return _corners(mean[:, :2], mean[:, 2] * h, h)

    def _process_variance(self, height: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """(T, 3, 4) noise covariance (layout of ``cov``) for boxes of ``height``."""
        h = np.maximum(height, 1e-6)[:, None, None]
        return (h * weight + self._process_constant) ** 2

    def initiate(self, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        measurement = self.to_measurement(boxes)
        mean = np.concatenate([measurement, np.zeros_like(measurement)], axis=1)
        return mean, self._process_variance(measurement[:, 3], self._initial_weight)

    def predict(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return kalman_predict(mean, cov, self._process_variance(mean[:, 3], self._process_weight))

    def measurement_noise(self, mean: np.ndarray) -> np.ndarray:
        """(T, 4) variances of measuring the boxes of (predicted) state ``mean``."""
        h = np.maximum(mean[:, 3], 1e-6)[:, None]
        return (h * self._measurement_weight) ** 2 + self._measurement_aspect

    def update(self, mean: np.ndarray, cov: np.ndarray, boxes: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray]:
        return self.update_measured(mean, cov, self.to_measurement(boxes))

    def update_measured(self, mean: np.ndarray, cov: np.ndarray, measurement: np.ndarray,
                        ) -> tuple[np.ndarray, np.ndarray]:
        """``update`` with boxes already converted by ``to_measurement``."""
        return kalman_update(mean, cov, measurement, self.measurement_noise(mean))
