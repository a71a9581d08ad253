"""Frozen-detector observations cached once per frame: training the temporal part cheaply.

With the detector frozen and no augmentation, a frame's candidates and tap features are a
pure function of the image (``TemporalDetector.observe``), so running the detector again at
every step of every epoch repeats the same work. Caching them makes a training step cost
only the LSTM's forward and backward pass — on a CPU the difference between minutes and
hours. The price is no augmentation (``data.cache_candidates: false`` trains on augmented
clips through the detector instead). Features are stored as float16 to halve the memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor
from tqdm import tqdm

from roadsight.core.distributed import WHOLE, Shard
from roadsight.datasets.clips import TrackingClips
from roadsight.datasets.epochs import epoch_indices
from roadsight.video.candidates import FrameCandidates


@dataclass(frozen=True)
class _Observation:
    boxes: Tensor
    scores: Tensor
    features: Tensor
    target: dict[str, Tensor]


class CandidateCache:
    """Observations and targets of every frame of ``clips``' sequences (CPU tensors)."""

    def __init__(self, model, clips: TrackingClips, device: str = "cpu",
                 progress: bool = True) -> None:
        self.clips = clips
        self.frames: dict[tuple[str, int], _Observation] = {}
        self.stride, self.image_size = 0, (clips.height, clips.width)
        wanted = sorted({(seq, start + t) for seq, start in clips.starts
                         for t in range(clips.clip_length)})
        model.eval().to(device)
        with torch.no_grad():
            for seq, frame in tqdm(wanted, desc="cache detector outputs", disable=not progress,
                                   leave=False):
                sample = clips.sample(seq, frame, None, None)
                seen = model.observe(sample.image[None].to(device))
                self.stride = seen.stride
                self.frames[seq, frame] = _Observation(
                    boxes=seen.boxes[0].cpu(), scores=seen.scores[0].cpu(),
                    features=seen.features[0].to(torch.float16).cpu(),
                    target={"boxes": sample.boxes, "labels": sample.labels,
                            "ignore": sample.ignore})

    def batch(self, indices: Sequence[int], device: str = "cpu",
              ) -> tuple[list[FrameCandidates], list[list[dict[str, Tensor]]]]:
        """Per time step one batched observation, and targets[b][t], for clip ``indices``."""
        steps, targets = [], [[] for _ in indices]
        for t in range(self.clips.clip_length):
            picked = []
            for b, index in enumerate(indices):
                seq, start = self.clips.starts[index]
                picked.append(self.frames[seq, start + t])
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

    def __call__(self, step: int, shard: Shard = WHOLE):
        """The batch of ``step``, or the ``shard`` of it one process of several computes."""
        indices = self.indices(step)
        return self.cache.batch([indices[p] for p in shard.positions(self.batch_size)])
