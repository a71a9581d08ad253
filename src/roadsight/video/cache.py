"""Frozen-detector observations cached once per frame: training the temporal part cheaply.

With the detector frozen, a frame's candidates and tap features are a pure function of the
(augmented) image (``TemporalDetector.observe``), so running the detector again at every step
of every epoch repeats the same work. Caching them makes a training step cost only the LSTM's
forward and backward pass — on a CPU the difference between minutes and hours.

Augmentation survives the cache as **views**: view 0 is the plain frame, view ``v >= 1`` is
every frame augmented with one fixed transform (``data.augment`` drawn from the seed
``view_seed(seed, v)``: the same scale, shift, flip and colour for every frame of every
sequence). The detector runs once per frame and view, on the augmented image, so a cached
view is exactly what the detector would see on that augmented clip — maps and boxes agree by
construction. Each training clip picks one view for all its frames, so motion stays real
motion. ``data.cache_candidates: false`` instead augments every clip afresh through the
detector (slower, unlimited transforms). Features are stored as float16 to halve the memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from roadsight.core.distributed import WHOLE, Shard
from roadsight.core.errors import RoadsightError
from roadsight.core.seeding import step_rng
from roadsight.datasets.clips import TrackingClips
from roadsight.datasets.epochs import epoch_indices
from roadsight.datasets.transforms import AugmentConfig
from roadsight.video.candidates import FrameCandidates


def view_seed(seed: int, view: int) -> int | None:
    """The augmentation seed of cached view ``view`` (None: view 0, the plain frame)."""
    if view == 0:
        return None
    return int(np.random.default_rng([int(seed), int(view), 1]).integers(2**62))


@dataclass(frozen=True)
class _Observation:
    boxes: Tensor
    scores: Tensor
    features: Tensor
    target: dict[str, Tensor]


class CandidateCache:
    """Observations and targets of every frame of ``clips``' sequences in ``views`` views.

    ``views=1`` caches the plain frames only; more views need ``augment`` (see the module
    docstring). CPU tensors, keyed by (sequence, frame, view). ``plain_from``: a cache of the
    same clips and frozen part made for another seed, whose view 0 (the plain frames, the
    same for every seed) is reused instead of observed again.
    """

    def __init__(self, model, clips: TrackingClips, device: str = "cpu",
                 progress: bool = True, views: int = 1, augment: AugmentConfig | None = None,
                 seed: int = 0, plain_from: CandidateCache | None = None) -> None:
        if views < 1:
            raise RoadsightError(f"data.cached_views must be at least 1, not {views}")
        if views > 1 and augment is None:
            raise RoadsightError("data.cached_views > 1 needs data.augment (the views are "
                                 "augmented copies)")
        self.clips, self.views = clips, views
        self.frames: dict[tuple[str, int, int], _Observation] = {}
        self.stride, self.image_size = 0, (clips.height, clips.width)
        wanted = sorted({(seq, start + t, v) for seq, start in clips.starts
                         for t in range(clips.clip_length) for v in range(views)})
        if plain_from is not None:
            # view 0 does not depend on the seed: take it from another seed's cache
            known = {k: o for k, o in plain_from.frames.items() if k[2] == 0}
            self.frames.update((k, known[k]) for k in wanted if k in known)
            self.stride = plain_from.stride
            wanted = [k for k in wanted if k not in self.frames]
        model.eval().to(device)
        with torch.no_grad():
            for seq, frame, view in tqdm(wanted, desc="cache detector outputs",
                                         disable=not progress, leave=False):
                sample = clips.sample(seq, frame, view_seed(seed, view),
                                      augment if view else None)
                seen = model.observe(sample.image[None].to(device))
                self.stride = seen.stride
                self.frames[seq, frame, view] = _Observation(
                    boxes=seen.boxes[0].cpu(), scores=seen.scores[0].cpu(),
                    features=seen.features[0].to(torch.float16).cpu(),
                    target={"boxes": sample.boxes, "labels": sample.labels,
                            "ignore": sample.ignore})

    def batch(self, indices: Sequence[int], device: str = "cpu",
              views: Sequence[int] | None = None,
              ) -> tuple[list[FrameCandidates], list[list[dict[str, Tensor]]]]:
        """Per time step one batched observation, and targets[b][t], for clip ``indices``.

        ``views[b]``: the cached view clip ``b`` is read in, for all its frames (default 0).
        """
        views = [0] * len(indices) if views is None else list(views)
        steps, targets = [], [[] for _ in indices]
        for t in range(self.clips.clip_length):
            picked = []
            for b, index in enumerate(indices):
                seq, start = self.clips.starts[index]
                picked.append(self.frames[seq, start + t, views[b]])
                targets[b].append(picked[-1].target)
            steps.append(FrameCandidates(
                boxes=torch.stack([o.boxes for o in picked]).to(device),
                scores=torch.stack([o.scores for o in picked]).to(device),
                features=torch.stack([o.features for o in picked]).to(device, torch.float32),
                stride=self.stride, image_size=self.image_size))
        return steps, targets


class CachedClipBatches:
    """``batches(step)``: cached clips of a step, pure in (seed, step) like ``ClipBatches``."""

    def __init__(self, cache: CandidateCache, batch_size: int, seed: int) -> None:
        self.cache = cache
        self.batch_size = batch_size
        self.seed = seed

    def indices(self, step: int) -> list[int]:
        return epoch_indices(len(self.cache.clips), self.batch_size, self.seed, step, stream=2)

    def views(self, step: int) -> list[int]:
        """The view of each clip of ``step`` (pure in (seed, step), like the clip choice)."""
        rng = step_rng(self.seed, step, stream=3)
        return [int(v) for v in rng.integers(self.cache.views, size=self.batch_size)]

    def __call__(self, step: int, shard: Shard = WHOLE):
        """The batch of ``step``, or the ``shard`` of it one process of several computes."""
        indices, views = self.indices(step), self.views(step)
        part = shard.positions(self.batch_size)
        return self.cache.batch([indices[p] for p in part], views=[views[p] for p in part])
