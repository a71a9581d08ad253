"""Batches from several roots: each root's share holds in every batch and over many steps."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.datasets.detection import DetectionBatches
from roadsight.datasets.epochs import epoch_indices
from roadsight.datasets.mixed import MixedBatches, normalise_mix, root_of_positions


class Frames:
    """Only the length matters to the index rule."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n


@pytest.mark.parametrize("mix", [[0.5, 0.5], [0.7, 0.3], [0.6, 0.25, 0.15], [1, 3]])
def test_batch_shares_hold_over_many_steps(mix) -> None:
    weights = normalise_mix(mix, len(mix))
    batches = MixedBatches([Frames(n) for n in (300, 20, 7)[:len(mix)]], weights, 8, 0,
                           [None] * len(mix))
    counts = np.array([[sum(r == k for r, _ in batches.sources(step)) for k in range(len(mix))]
                       for step in range(1, 401)])
    assert (counts.sum(axis=1) == 8).all()
    # Over 400 steps (3200 images) each root's share is within 0.5 % of its weight ...
    np.testing.assert_allclose(counts.sum(axis=0) / counts.sum(), weights, atol=0.005)
    # ... and no single batch strays more than 2 images from it.
    assert np.abs(counts - 8 * weights).max() <= 2


def test_each_root_is_walked_in_epochs() -> None:
    """Within a root, every frame comes once before any comes twice (per-epoch orders)."""
    batches = MixedBatches([Frames(50), Frames(5)], normalise_mix([0.5, 0.5], 2), 4, 3,
                           [None, None])
    drawn = [i for step in range(1, 11) for r, i in batches.sources(step) if r == 1]
    assert len(drawn) >= 15
    for start in range(0, 15, 5):
        assert sorted(drawn[start:start + 5]) == list(range(5))


def test_one_root_draws_like_a_single_root() -> None:
    batches = MixedBatches([Frames(13)], normalise_mix(None, 1), 5, 7, [None])
    for step in (1, 2, 9, 40):
        assert [i for _, i in batches.sources(step)] == epoch_indices(13, 5, 7, step, stream=1)
        assert [i for _, i in batches.sources(step)] == DetectionBatches(
            Frames(13), 5, 7, None).indices(step)


def test_zero_weight_root_is_never_drawn() -> None:
    roots = root_of_positions(np.arange(1000), np.array([0.0, 0.4, 0.6]))
    assert 0 not in roots and set(roots) == {1, 2}


@pytest.mark.parametrize("mix, roots, needle", [([0.5], 2, "1 weights for 2"),
                                                ([-1, 2], 2, ">= 0"), ([0, 0], 2, "not all 0")])
def test_bad_mix_is_refused(mix, roots, needle) -> None:
    with pytest.raises(RoadsightError, match=needle):
        normalise_mix(mix, roots)
