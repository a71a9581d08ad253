"""Steering sequences for truncated BPTT (chapter 5): N sequences x M consecutive frames.

A batch (section 5.3) is N = 4 sequences of M = 10 consecutive frames, each starting at a
random frame, never crossing a recording boundary (a jump in time would teach the LSTM a
teleport). The same augmentation is drawn once per sequence and applied to all its frames, so
the motion between frames stays physically consistent. ``batch_at(step)`` is a pure function
of ``(seed, step)`` (``core.seeding.step_rng``), which is what makes a resumed run exact.

Sign convention (Udacity): positive steering turns right. The left camera sees the road as if
the car were further left, so it needs more right steering: ``+side_offset``; the right camera
``-side_offset``. Shifting the image content right by ``dx`` pixels shows the car further left
of the lane: ``+dx * steer_per_px``. A horizontal flip negates everything.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roadsight.core.distributed import WHOLE, Shard
from roadsight.core.errors import RoadsightError
from roadsight.core.seeding import step_rng
from roadsight.formats.udacity import DrivingLog, read_camera_image


@dataclass
class AugmentConfig:
    """Per-sequence augmentation (section 5.4: simulator and real-road strategies)."""

    side_cameras: float = 0.5  # probability of using the left or right camera instead
    side_offset: float = 0.25  # steering added for the left camera, subtracted for the right
    flip: float = 0.5  # probability of a horizontal flip (negates steering)
    brightness: tuple[float, float] = (1.0, 1.0)  # HSV V scale range; (1, 1) = off
    shift_x_px: float = 0.0  # max |horizontal shift|, pixels of the *source* image width
    steer_per_px: float = 0.004  # steering offset per source pixel of horizontal shift
    shift_y_px: float = 0.0  # max |vertical shift|, source pixels (no steering change)
    source_width: int = 320  # width the pixel numbers above refer to (320 simulator, 640 real)


@dataclass
class SequenceConfig:
    """How batches are cut from a log."""

    sequences: int = 4  # N
    frames: int = 10  # M
    frame_size: tuple[int, int] = (40, 80)  # (H, W) frames are resized to before augmenting
    cache: bool = True  # keep decoded frames in memory (a 4000-row log at 40x80: ~115 MB)
    # Share of windows drawn from "curved" windows (some |steering| >= curve_threshold);
    # 0 draws every window with the same probability (the data's own balance).
    curved_share: float = 0.0
    curve_threshold: float = 0.05
    augment: AugmentConfig = dataclasses.field(default_factory=AugmentConfig)


@dataclass(frozen=True)
class SequenceAugmentation:
    """One draw of the augmentation, shared by every frame of a sequence."""

    camera: str = "center"
    flip: bool = False
    brightness: float = 1.0
    shift_x: float = 0.0  # source pixels, + moves the content right
    shift_y: float = 0.0  # source pixels, + moves the content down

    def steering(self, steering: np.ndarray, config: AugmentConfig) -> np.ndarray:
        """The label that goes with the augmented frames."""
        offset = {"center": 0.0, "left": config.side_offset, "right": -config.side_offset}
        out = np.asarray(steering, dtype=np.float64) + offset[self.camera] \
            + self.shift_x * config.steer_per_px
        return -out if self.flip else out

    def frames(self, frames: np.ndarray, config: AugmentConfig) -> np.ndarray:
        """Apply to ``(M, H, W, 3)`` uint8 frames (already resized); returns a new array."""
        out = frames
        scale = frames.shape[2] / config.source_width
        dx, dy = round(self.shift_x * scale), round(self.shift_y * scale)
        if dx or dy:
            out = shift_frames(out, dx, dy)
        if self.brightness != 1.0:
            out = scale_value(out, self.brightness)
        if self.flip:
            out = out[:, :, ::-1]
        return np.ascontiguousarray(out)


def draw_augmentation(rng: np.random.Generator, config: AugmentConfig,
                      side_cameras: bool = True) -> SequenceAugmentation:
    """Draw one sequence's augmentation; always consumes the same numbers (reproducible)."""
    u_side, u_camera, u_flip, u_bright, u_x, u_y = rng.random(6)
    camera = "center"
    if side_cameras and u_side < config.side_cameras:
        camera = "left" if u_camera < 0.5 else "right"
    low, high = config.brightness
    return SequenceAugmentation(
        camera=camera,
        flip=bool(u_flip < config.flip),
        brightness=float(low + (high - low) * u_bright),
        shift_x=float((2 * u_x - 1) * config.shift_x_px),
        shift_y=float((2 * u_y - 1) * config.shift_y_px),
    )


def shift_frames(frames: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """Translate ``(M, H, W, C)`` frames by whole pixels, repeating the edge pixels."""
    _, h, w, _ = frames.shape
    ys = np.clip(np.arange(h) - dy, 0, h - 1)
    xs = np.clip(np.arange(w) - dx, 0, w - 1)
    return frames[:, ys][:, :, xs]


def scale_value(frames: np.ndarray, factor: float) -> np.ndarray:
    """Scale HSV brightness V = max(R, G, B) by ``factor``, keeping hue and saturation.

    Scaling R, G, B by V'/V leaves H and S unchanged exactly, so no HSV round trip is needed;
    V' is clipped to 255 as an HSV implementation would.
    """
    rgb = frames.astype(np.float32)
    value = rgb.max(axis=-1, keepdims=True)
    new_value = np.minimum(value * factor, 255.0)
    ratio = np.divide(new_value, value, out=np.ones_like(value), where=value > 0)
    return np.clip(np.rint(rgb * ratio), 0, 255).astype(np.uint8)


def prepare_frame(rgb: np.ndarray, frame_size: tuple[int, int]) -> np.ndarray:
    """Resize an RGB uint8 frame to ``(H, W)`` exactly as the training data was resized.

    Live driving (server, closed loop) must call this too: the model then sees frames made
    the same way as in training. Antialiased bilinear on the uint8 tensor (torch's PIL-style
    kernel: within one grey level of Pillow's BILINEAR, ~4x faster on a 160x320 simulator
    frame, which is a third of a live ``step()``).
    """
    import torch
    import torch.nn.functional as F

    h, w = frame_size
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.shape[:2] == (h, w):
        return rgb
    # A writable array: torch warns on read-only ones (decoded images often are).
    image = torch.from_numpy(np.require(rgb, requirements=["W"])).permute(2, 0, 1)[None]
    resized = F.interpolate(image, size=(h, w), mode="bilinear", align_corners=False,
                            antialias=True)
    return np.ascontiguousarray(resized[0].permute(1, 2, 0).numpy())


class FrameStore:
    """Decoded, resized frames by path (optionally cached: every step reuses most of them)."""

    def __init__(self, frame_size: tuple[int, int], cache: bool = True) -> None:
        self.frame_size = tuple(frame_size)
        self.cache = cache
        self._frames: dict[str, np.ndarray] = {}

    def __call__(self, path: str) -> np.ndarray:
        frame = self._frames.get(path)
        if frame is None:
            frame = prepare_frame(read_camera_image(path), self.frame_size)
            if self.cache:
                self._frames[path] = frame
        return frame

    def many(self, paths: tuple[str, ...] | list[str]) -> np.ndarray:
        """``(len(paths), H, W, 3)`` uint8."""
        return np.stack([self(p) for p in paths])


def sequence_starts(log: DrivingLog, length: int) -> np.ndarray:
    """Every first frame of a window of ``length`` frames inside one recording."""
    starts = [np.arange(r.start, r.stop - length + 1) for r in log.recordings()
              if r.stop - r.start >= length]
    return np.concatenate(starts) if starts else np.zeros(0, dtype=np.int64)


def time_split(log: DrivingLog, val: float = 0.0, test: float = 0.2
               ) -> tuple[DrivingLog, DrivingLog, DrivingLog]:
    """Time-ordered train / val / test blocks (never random frames: neighbours are
    near-duplicates, so a random split would leak the test set into training)."""
    if not 0 <= val < 1 or not 0 <= test < 1 or val + test >= 1:
        raise RoadsightError(f"bad split fractions val={val}, test={test}: need val, test >= 0 "
                             "and val + test < 1")
    n = len(log)
    a = round(n * (1 - val - test))
    b = round(n * (1 - test))
    return log[:a], log[a:b], log[b:]


class SteeringSequences:
    """Batches of N x M consecutive frames from a log, for ``core.trainer.fit``.

    A batch is a dict of numpy arrays: ``frames`` (N, M, H, W, 3) uint8, ``steering`` and
    ``throttle`` (N, M) float64 (the labels after augmentation; throttle 0 where unknown),
    ``throttle_mask`` (N, M) float64 (0 where the data has no throttle), ``start`` (N,) int64.
    """

    def __init__(self, log: DrivingLog, config: SequenceConfig, seed: int,
                 store: FrameStore | None = None) -> None:
        self.log = log
        self.config = config
        self.seed = int(seed)
        self.store = store or FrameStore(config.frame_size, config.cache)
        self.starts = sequence_starts(log, config.frames)
        if len(self.starts) == 0:
            raise RoadsightError(f"{log.path}: no recording has {config.frames} consecutive "
                                 f"frames ({len(log)} rows in {log.n_recordings} recordings)")
        self.has_sides = log.left is not None and log.right is not None
        if not 0 <= config.curved_share <= 1:
            raise RoadsightError(f"sequences.curved_share={config.curved_share}: a share in "
                                 "[0, 1]")
        self.curved, self.straight = self.starts, self.starts
        if config.curved_share > 0:
            self.curved, self.straight = split_curved(log, self.starts, config.frames,
                                                      config.curve_threshold)

    def draw(self, step: int) -> tuple[np.ndarray, list[SequenceAugmentation]]:
        """Start rows and augmentations of ``step`` (no image decoding: cheap)."""
        rng = step_rng(self.seed, step)
        n = self.config.sequences
        starts = self.starts[rng.integers(0, len(self.starts), n)]
        if self.config.curved_share > 0 and len(self.curved) and len(self.straight):
            pick_curved = rng.random(n) < self.config.curved_share
            curved = self.curved[rng.integers(0, len(self.curved), n)]
            straight = self.straight[rng.integers(0, len(self.straight), n)]
            starts = np.where(pick_curved, curved, straight)
        augs = [draw_augmentation(rng, self.config.augment, self.has_sides) for _ in starts]
        return starts, augs

    def steering_at(self, step: int) -> np.ndarray:
        """The augmented steering labels of ``step`` alone (for Fig. 5.9's histogram)."""
        starts, augs = self.draw(step)
        m = self.config.frames
        return np.stack([aug.steering(self.log.steering[s:s + m], self.config.augment)
                         for s, aug in zip(starts, augs, strict=True)])

    def batch_at(self, step: int, shard: Shard = WHOLE) -> dict[str, np.ndarray]:
        """The batch of ``step``, or the ``shard`` of it one process of several computes (the
        whole step's draw is cheap, so every process draws it and keeps its part)."""
        starts, augs = self.draw(step)
        part = shard.positions(len(starts))
        starts, augs = starts[part.start:part.stop], augs[part.start:part.stop]
        m, cfg = self.config.frames, self.config.augment
        frames, steering, throttle = [], [], []
        for start, aug in zip(starts, augs, strict=True):
            rows = slice(int(start), int(start) + m)
            paths = getattr(self.log, aug.camera)[rows]
            frames.append(aug.frames(self.store.many(paths), cfg))
            steering.append(aug.steering(self.log.steering[rows], cfg))
            throttle.append(self.log.throttle[rows])
        throttle_arr, steering_arr = np.stack(throttle), np.stack(steering)
        mask = np.isfinite(throttle_arr).astype(np.float64)
        return {
            "frames": np.stack(frames),
            "steering": steering_arr,  # NaN where a protocol hides the label
            "steering_mask": np.isfinite(steering_arr).astype(np.float64),
            "throttle": np.nan_to_num(throttle_arr, nan=0.0),
            "throttle_mask": mask,
            "start": starts.astype(np.int64),
            "step": np.int64(step),
        }


def split_curved(log: DrivingLog, starts: np.ndarray, length: int, threshold: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Window starts with some ``|steering| >= threshold`` in their ``length`` frames, and the
    others (for ``curved_share`` sampling)."""
    big = np.nan_to_num(np.abs(log.steering), nan=0.0) >= threshold
    counts = np.concatenate([[0], np.cumsum(big)])
    curved = (counts[starts + length] - counts[starts]) > 0
    return starts[curved], starts[~curved]


def looks_keyboard_driven(steering: np.ndarray) -> tuple[bool, float]:
    """(keyboard?, share of exact zeros): keyboard logs are mostly exact zeros between
    short key-press ramps; a mouse or joystick log almost never holds exactly 0."""
    s = np.asarray(steering, dtype=np.float64)
    s = s[np.isfinite(s)]
    zeros = float((s == 0).mean()) if len(s) else 0.0
    return zeros >= 0.5, zeros


def row_times(log: DrivingLog) -> np.ndarray:
    """Seconds of every row: the file-name timestamps, or 0.1 s per row where a log has none
    (recordings then count as far apart)."""
    t = np.asarray(log.timestamp, dtype=np.float64)
    if np.all(np.isfinite(t)):
        return t
    return np.arange(len(log)) * 0.1 + log.recording * 1e6


def smooth_labels(log: DrivingLog, window_s: float) -> np.ndarray:
    """Each label averaged over the rows of its recording within ``window_s / 2`` seconds
    (NaN labels, hidden by a protocol, are left out of the means and stay NaN)."""
    times, steering = row_times(log), np.asarray(log.steering, dtype=np.float64)
    out = steering.copy()
    for rows in log.recordings():
        t, s = times[rows], steering[rows]
        lo = np.searchsorted(t, t - window_s / 2, side="left")
        hi = np.searchsorted(t, t + window_s / 2, side="right")
        ok = np.isfinite(s)
        total = np.concatenate([[0.0], np.cumsum(np.where(ok, s, 0.0))])
        count = np.concatenate([[0], np.cumsum(ok)])
        n = count[hi] - count[lo]
        mean = np.divide(total[hi] - total[lo], n, out=np.full(len(s), np.nan), where=n > 0)
        out[rows] = np.where(ok, mean, np.nan)
    return out


def smooth_steering(log: DrivingLog, seconds: float) -> DrivingLog:
    """The log with each steering label averaged over ``seconds`` (centred, inside its
    recording): key-press spikes become the curve's mean steering."""
    return dataclasses.replace(log, steering=smooth_labels(log, seconds))


def load_recording_frames(log: DrivingLog, store: FrameStore, rows: slice | None = None
                          ) -> np.ndarray:
    """Centre-camera frames of ``rows`` (all by default) as (T, H, W, 3) uint8, for evaluation."""
    rows = rows or slice(0, len(log))
    return store.many(log.center[rows])


def describe(log: DrivingLog) -> str:
    """One line about a log, for the CLI."""
    return (f"{Path(log.path).name}: {len(log)} frames in {log.n_recordings} recording(s), "
            f"{log.skipped} skipped; steering in {log.steering_unit}")
