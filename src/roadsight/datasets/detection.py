"""Detection frames from a KITTI object root, as network-resolution tensors with targets.

Targets keep KITTI's semantics: boxes of the model's classes are positives; DontCare boxes,
boxes of other classes (Van for a Car model: KITTI's evaluator ignores those too) and boxes
below ``min_height`` are *ignore regions*, which give the matcher no negatives.

``batch_at(step)`` (via :class:`DetectionBatches`) is a pure function of ``(seed, step)``:
frames come from a per-epoch permutation of the seed and each sample's augmentation from
``core.seeding.sample_rng(seed, step, position)``, which core.trainer's exact resume relies on
(and, position by position, its data-parallel runs).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from roadsight.core.distributed import WHOLE, Shard
from roadsight.core.errors import RoadsightError
from roadsight.core.seeding import sample_rng
from roadsight.datasets.epochs import epoch_indices
from roadsight.datasets.transforms import AugmentConfig, DetectionSample, augment
from roadsight.formats.kitti_object import KittiObjectRoot, ObjectLabels, read_image, read_labels


def split_frames(root: KittiObjectRoot, split: str | None) -> list[str]:
    """Frame ids of ``ImageSets/<split>.txt``, or every frame when ``split`` is None/"all"."""
    from roadsight.formats.kitti_object import read_split

    if split in (None, "all"):
        return root.frame_ids()
    path = root.split_path(split)
    if not Path(path).exists():
        raise RoadsightError(f"{path}: split file not found (write one with "
                             f"`roadsight data split`, or use the split 'all')")
    return read_split(path)


def targets_from_labels(labels: ObjectLabels, classes: Sequence[str]) -> dict[str, np.ndarray]:
    """Split one frame's labels into trainable boxes and ignore regions (numpy, float32)."""
    index = {name: i + 1 for i, name in enumerate(classes)}
    boxes = labels.bbox
    positive = np.array([t in index for t in labels.type], dtype=bool)
    return {
        "boxes": boxes[positive].astype(np.float32),
        "labels": np.array([index[t] for t in labels.type[positive]], dtype=np.int64),
        "truncated": labels.truncated[positive].astype(np.float32),
        "occluded": labels.occluded[positive].astype(np.int64),
        "ignore": boxes[~positive].astype(np.float32),
    }


class DetectionFrames:
    """The frames of a KITTI object root (one split), with an in-memory image cache.

    ``input_size`` is the network input (width, height). Decoded images are cached up to
    ``cache_mb`` so training on a few hundred frames does not decode PNGs every step.
    """

    def __init__(self, root: str | Path, classes: Sequence[str], input_size: Sequence[int],
                 split: str | None = None, frame_ids: Sequence[str] | None = None,
                 min_height: float = 0.0, cache_mb: int = 2048) -> None:
        self.root = KittiObjectRoot(root)
        self.frame_ids = list(frame_ids) if frame_ids is not None else split_frames(self.root,
                                                                                    split)
        if not self.frame_ids:
            raise RoadsightError(f"{root}: no frames (split {split!r})")
        self.classes = list(classes)
        self.width, self.height = int(input_size[0]), int(input_size[1])
        self.min_height = min_height
        self._labels: dict[int, ObjectLabels] = {}
        self._images: dict[int, np.ndarray] = {}
        self._cache_bytes, self._cache_limit = 0, cache_mb * 2**20
        self.paste_bank: list = []  # real object crops for copy-paste (datasets.copy_paste)

    def __len__(self) -> int:
        return len(self.frame_ids)

    def labels(self, index: int) -> ObjectLabels:
        """Ground truth of frame ``index`` in original image pixels."""
        if index not in self._labels:
            self._labels[index] = read_labels(self.root.label_path(self.frame_ids[index]))
        return self._labels[index]

    def image(self, index: int) -> np.ndarray:
        """RGB ``H×W×3`` uint8 of frame ``index`` (cached while the budget lasts)."""
        if index in self._images:
            return self._images[index]
        rgb = read_image(self.root.image_path(self.frame_ids[index]))
        if self._cache_bytes + rgb.nbytes <= self._cache_limit:
            self._images[index] = rgb
            self._cache_bytes += rgb.nbytes
        return rgb

    def sample(self, index: int, rng: np.random.Generator | None = None,
               config: AugmentConfig | None = None) -> DetectionSample:
        """Frame ``index`` at network resolution, augmented when ``rng`` and ``config`` are set."""
        rgb = self.image(index)
        image = torch.from_numpy(np.array(rgb)).permute(2, 0, 1).float() / 255
        t = targets_from_labels(self.labels(index), self.classes)
        raw = DetectionSample(image=image, boxes=torch.from_numpy(t["boxes"]),
                              labels=torch.from_numpy(t["labels"]),
                              truncated=torch.from_numpy(t["truncated"]),
                              occluded=torch.from_numpy(t["occluded"]),
                              ignore=torch.from_numpy(t["ignore"]).reshape(-1, 4))
        if rng is not None and config is not None and config.copy_paste.prob > 0:
            from roadsight.datasets.copy_paste import paste_objects

            raw = paste_objects(raw, self.paste_bank, rng, config.copy_paste)
        out = augment(raw, (self.height, self.width), rng, config)
        if self.min_height > 0:
            low = (out.boxes[:, 3] - out.boxes[:, 1]) < self.min_height
            out = DetectionSample(image=out.image, boxes=out.boxes[~low],
                                  labels=out.labels[~low], truncated=out.truncated[~low],
                                  occluded=out.occluded[~low],
                                  ignore=torch.cat([out.ignore, out.boxes[low]]))
        return out


def collate(samples: Sequence[DetectionSample]) -> tuple[Tensor, list[dict[str, Tensor]]]:
    """Stack images ``(B, 3, H, W)``; targets stay one dict per image (counts differ)."""
    images = torch.stack([s.image for s in samples])
    targets = [{"boxes": s.boxes, "labels": s.labels, "ignore": s.ignore} for s in samples]
    return images, targets


class DetectionBatches:
    """``batches(step)``: the augmented batch of a training step, pure in ``(seed, step)``.

    Step ``s`` (1-based) takes positions ``(s-1)·B … s·B-1`` of an endless sequence of
    epochs, each epoch a permutation of the frames drawn from ``(seed, epoch)``.
    """

    def __init__(self, frames: DetectionFrames, batch_size: int, seed: int,
                 augment_config: AugmentConfig | None) -> None:
        self.frames = frames
        self.batch_size = batch_size
        self.seed = seed
        self.augment_config = augment_config

    def indices(self, step: int) -> list[int]:
        return epoch_indices(len(self.frames), self.batch_size, self.seed, step, stream=1)

    def __call__(self, step: int, shard: Shard = WHOLE
                 ) -> tuple[Tensor, list[dict[str, Tensor]]]:
        """The batch of ``step``, or the ``shard`` of it one process of several computes."""
        indices = self.indices(step)
        return collate([self.frames.sample(indices[p], sample_rng(self.seed, step, p),
                                           self.augment_config)
                        for p in shard.positions(self.batch_size)])
