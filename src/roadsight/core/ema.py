"""An exponential moving average of a model's weights, for ``core.trainer``.

Why: a few hundred steps from scratch end on weights that depend a lot on the last batches
(the demo's detector: Car Moderate 27-61 over three seeds); the average of the last ~1/(1-d)
steps' weights is a smoother, usually better model (Polyak averaging; Ultralytics' ModelEMA,
torchvision's classification reference). The averaging itself is torch's
``torch.optim.swa_utils.AveragedModel``; this file adds only the warm-up, which
``get_ema_avg_fn`` lacks: at update ``n`` the decay is ``min(decay, (1 + n) / (10 + n))``, so
the first steps' random weights fade out instead of dominating the average of a short run.
BatchNorm's running statistics are averaged with the weights (``use_buffers``).
"""

from __future__ import annotations

from typing import Any


def warmup_decay(decay: float, updates: int) -> float:
    """The decay applied at update number ``updates`` (0-based): ramps up to ``decay``."""
    return min(decay, (1 + updates) / (10 + updates))


def averaged_model(model: Any, decay: float) -> Any:
    """An ``AveragedModel`` of ``model`` keeping its exponential average with warm-up."""
    from torch.optim.swa_utils import AveragedModel

    def average(avg: Any, new: Any, updates: Any) -> Any:
        d = warmup_decay(decay, int(updates))
        # For integer buffers (BatchNorm's num_batches_tracked) the lerp is rounded down when
        # AveragedModel copies it back; they are counters nobody reads in eval mode.
        return avg + (new - avg) * (1 - d)

    return AveragedModel(model, avg_fn=average, use_buffers=True)
