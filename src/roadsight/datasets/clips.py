"""Clips of M consecutive frames from KITTI tracking sequences, for the temporal detector.

Ground truth comes through ``formats.kitti_tracking.object_frames`` (tracking labels seen as
object labels: truncation levels 0/1/2 -> 0.0/0.5/1.0, Person -> Person_sitting), then the
detector's own target rules (``datasets.detection.targets_from_labels``: other classes and
DontCare become ignore regions).

**One augmentation per clip**: every frame of a clip is augmented with a generator seeded
identically, so scale, shift, flip and colour jitter are the same across the clip — motion
between frames stays real motion, not augmentation noise.

``ClipBatches(step)`` is a pure function of ``(seed, step)`` (exact resume in core.trainer):
clip starts come from a per-epoch permutation of ``(seed, epoch)``, augmentation from
``core.seeding.step_rng(seed, step)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from roadsight.core.distributed import WHOLE, Shard
from roadsight.core.errors import RoadsightError
from roadsight.core.seeding import step_rng
from roadsight.datasets.detection import targets_from_labels
from roadsight.datasets.epochs import epoch_indices
from roadsight.datasets.transforms import AugmentConfig, DetectionSample, augment
from roadsight.formats.kitti_object import ObjectLabels, read_image
from roadsight.formats.kitti_tracking import KittiTrackingRoot, object_frames


class TrackingClips:
    """All clip start positions of ``sequences``; ``clip(i)`` loads one clip.

    ``input_size`` is the network input (width, height); ``n_frames`` optionally gives each
    sequence's length (a seqmap's), otherwise the image folder is counted.
    """

    def __init__(self, root: str | Path, sequences: Sequence[str], classes: Sequence[str],
                 input_size: Sequence[int], clip_length: int,
                 n_frames: dict[str, int] | None = None, cache_mb: int = 1024) -> None:
        self.root = KittiTrackingRoot(root)
        self.classes = list(classes)
        self.width, self.height = int(input_size[0]), int(input_size[1])
        self.clip_length = clip_length
        self.labels: dict[str, list[ObjectLabels]] = {}
        for seq in sequences:
            if self.root.frame_count(seq) is None:
                raise RoadsightError(f"{self.root.image_dir(seq)}: no images for sequence {seq}")
            frames = object_frames(self.root, [seq], n_frames)
            self.labels[seq] = [labels for _, labels in frames]
        self.starts = [(seq, t) for seq, frames in self.labels.items()
                       for t in range(len(frames) - clip_length + 1)]
        if not self.starts:
            raise RoadsightError(f"no sequence of {list(sequences)} has {clip_length} frames")
        self._images: dict[tuple[str, int], np.ndarray] = {}
        self._cache_bytes, self._cache_limit = 0, cache_mb * 2**20

    def __len__(self) -> int:
        return len(self.starts)

    def image(self, seq: str, frame: int) -> np.ndarray:
        key = (seq, frame)
        if key in self._images:
            return self._images[key]
        rgb = read_image(self.root.image_path(seq, frame))
        if self._cache_bytes + rgb.nbytes <= self._cache_limit:
            self._images[key] = rgb
            self._cache_bytes += rgb.nbytes
        return rgb

    def sample(self, seq: str, frame: int, clip_seed: int | None,
               config: AugmentConfig | None) -> DetectionSample:
        """One frame at network resolution; the same ``clip_seed`` = the same augmentation."""
        rgb = self.image(seq, frame)
        t = targets_from_labels(self.labels[seq][frame], self.classes)
        raw = DetectionSample(
            image=torch.from_numpy(np.array(rgb)).permute(2, 0, 1).float() / 255,
            boxes=torch.from_numpy(t["boxes"]), labels=torch.from_numpy(t["labels"]),
            truncated=torch.from_numpy(t["truncated"]), occluded=torch.from_numpy(t["occluded"]),
            ignore=torch.from_numpy(t["ignore"]).reshape(-1, 4))
        rng = None if clip_seed is None else np.random.default_rng(clip_seed)
        return augment(raw, (self.height, self.width), rng, config)

    def clip(self, index: int, clip_seed: int | None = None,
             config: AugmentConfig | None = None) -> tuple[Tensor, list[dict[str, Tensor]]]:
        """Images (M, 3, H, W) and one target dict per frame (input pixels)."""
        seq, start = self.starts[index]
        samples = [self.sample(seq, start + t, clip_seed, config)
                   for t in range(self.clip_length)]
        images = torch.stack([s.image for s in samples])
        targets = [{"boxes": s.boxes, "labels": s.labels, "ignore": s.ignore} for s in samples]
        return images, targets


class ClipBatches:
    """``batches(step)`` -> (images (B, M, 3, H, W), targets[b][t]), pure in (seed, step)."""

    def __init__(self, clips: TrackingClips, batch_size: int, seed: int,
                 augment_config: AugmentConfig | None) -> None:
        self.clips = clips
        self.batch_size = batch_size
        self.seed = seed
        self.augment_config = augment_config

    def indices(self, step: int) -> list[int]:
        return epoch_indices(len(self.clips), self.batch_size, self.seed, step, stream=2)

    def __call__(self, step: int, shard: Shard = WHOLE
                 ) -> tuple[Tensor, list[list[dict[str, Tensor]]]]:
        """The batch of ``step``, or the ``shard`` of it one process of several computes."""
        rng = step_rng(self.seed, step)
        indices = self.indices(step)
        # Every clip's seed is drawn, whichever clips this process builds: cheap, and the
        # clip at a position is the same for any number of processes.
        seeds = [int(rng.integers(2**62)) for _ in indices]
        images, targets = [], []
        for position in shard.positions(self.batch_size):
            clip_seed = seeds[position] if self.augment_config is not None else None
            clip_images, clip_targets = self.clips.clip(indices[position], clip_seed,
                                                        self.augment_config)
            images.append(clip_images)
            targets.append(clip_targets)
        return torch.stack(images), targets
