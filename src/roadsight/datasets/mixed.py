"""Batches drawn from several detection roots, each root a fixed share of every batch.

Why a low-discrepancy rule and not a random draw per image: with a handful of real frames
next to hundreds of synthetic ones, the real share of each batch is the knob that matters,
and a random draw of 8 images lets it swing from 0 to 8. Position ``p`` of the endless
sequence of training images goes to the root whose slice of ``[0, 1)`` (cumulative weights)
holds ``frac(p·φ)`` (φ the golden ratio's conjugate): every batch then holds each root's
share to within an image or two, and over ``N`` images the shares are off by ``O(log N / N)``.
Inside a root the images follow the same per-epoch permutations as a single root
(``datasets.epochs``), each root with its own stream, so a batch stays a pure function of
``(seed, step)``, which core.trainer's exact resume relies on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch import Tensor

from roadsight.core.distributed import WHOLE, Shard
from roadsight.core.errors import RoadsightError
from roadsight.core.seeding import sample_rng
from roadsight.datasets.detection import DetectionFrames, collate
from roadsight.datasets.transforms import AugmentConfig

GOLDEN = (np.sqrt(5.0) - 1) / 2


def normalise_mix(mix: Sequence[float] | None, roots: int) -> np.ndarray:
    """Weights of ``roots`` roots summing to 1 (equal shares when ``mix`` is None)."""
    if mix is None:
        return np.full(roots, 1.0 / roots)
    weights = np.asarray(mix, dtype=np.float64)
    if len(weights) != roots:
        raise RoadsightError(f"--mix has {len(weights)} weights for {roots} data roots "
                             f"(give one weight per --data, in order)")
    if (weights < 0).any() or weights.sum() <= 0:
        raise RoadsightError(f"--mix {','.join(map(str, mix))}: weights must be >= 0 and not "
                             f"all 0")
    return weights / weights.sum()


def root_of_positions(positions: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Root index of each position of the image sequence (see the module docstring)."""
    edges = np.cumsum(weights)[:-1]
    return np.searchsorted(edges, np.mod(positions * GOLDEN, 1.0), side="right")


class MixedBatches:
    """``batches(step)``: a batch of ``batch_size`` images from ``frames`` in ``weights``.

    ``augment_configs`` may differ per root (e.g. copy-paste only into some). With one root
    and weight 1 it draws the same images, augmented the same way, as
    :class:`DetectionBatches` would.
    """

    def __init__(self, frames: Sequence[DetectionFrames], weights: np.ndarray, batch_size: int,
                 seed: int, augment_configs: Sequence[AugmentConfig | None]) -> None:
        self.frames = list(frames)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.batch_size = batch_size
        self.seed = seed
        self.augment_configs = list(augment_configs)

    def sources(self, step: int) -> list[tuple[int, int]]:
        """(root, frame index) of each image of step ``step`` (1-based)."""
        start = (step - 1) * self.batch_size
        roots = root_of_positions(np.arange(start + self.batch_size), self.weights)
        out = []
        for k in range(start, start + self.batch_size):
            root = int(roots[k])
            # How many earlier images came from this root (with one root: all of them).
            rank = k if len(self.frames) == 1 else int(np.count_nonzero(roots[:k] == root))
            n = len(self.frames[root])
            epoch, offset = divmod(rank, n)
            # stream 1 + root: root 0 alone draws exactly like DetectionBatches (stream 1).
            order = np.random.default_rng([self.seed, epoch, 1 + root]).permutation(n)
            out.append((root, int(order[offset])))
        return out

    def __call__(self, step: int, shard: Shard = WHOLE
                 ) -> tuple[Tensor, list[dict[str, Tensor]]]:
        """The batch of ``step``, or the ``shard`` of it one process of several computes.

        Each image's augmentation draws from ``sample_rng(seed, step, position)``, so the image
        at a position is the same whatever the number of processes (``core.distributed``).
        """
        sources = self.sources(step)
        picked = [(p, *sources[p]) for p in shard.positions(self.batch_size)]
        return collate([self.frames[root].sample(i, sample_rng(self.seed, step, p),
                                                 self.augment_configs[root])
                        for p, root, i in picked])
