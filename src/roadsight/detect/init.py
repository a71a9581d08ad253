"""``detect train --init CKPT``: start a new run from a whole detector (trunk and head).

Unlike ``--resume`` (the same run continued: optimizer, schedule, step, RNG), ``--init`` takes
only the weights, e.g. of a synthetic-pretrained detector, and starts a fresh schedule on new
data. The head's outputs mean something only with the same classes, anchors and input size
(anchors are in input pixels), so those must match the new config, and are checked here with a
message naming what differs rather than a state-dict shape error or, worse, a silent load of
a head whose outputs mean other classes.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.errors import CheckpointError
from roadsight.detect.config import DetectConfig
from roadsight.detect.model import model_config_of


def init_weights(config: DetectConfig, path: str | Path) -> tuple[DetectConfig, dict[str, Any]]:
    """Check ``path`` fits ``config``; return the config (anchors filled in) and the weights.

    ``model.anchors: null`` (k-means) takes the checkpoint's anchors; set anchors must equal
    them. Classes, input size and the backbone (name, taps, BatchNorm, width) must match.
    """
    payload = load_checkpoint(path, "detect")
    theirs = model_config_of(payload["config"])
    ours = config.model
    differs = []
    if list(theirs.classes) != list(ours.classes):
        differs.append(f"classes {theirs.classes} in the checkpoint, {ours.classes} here")
    if list(theirs.input_size) != list(ours.input_size):
        differs.append(f"input size {theirs.input_size} in the checkpoint, "
                       f"{ours.input_size} here")
    if ours.anchors is not None and (
            np.shape(ours.anchors) != np.shape(theirs.anchors)
            or not np.allclose(ours.anchors, theirs.anchors, atol=1e-3)):
        differs.append(f"anchors {theirs.anchors} in the checkpoint, {ours.anchors} here")
    for field in ("name", "taps", "batch_norm", "wide"):
        a, b = getattr(theirs.backbone, field), getattr(ours.backbone, field)
        if a != b:
            differs.append(f"backbone {field} {a!r} in the checkpoint, {b!r} here")
    if differs:
        raise CheckpointError(f"--init {path}: does not fit this config: " + "; ".join(differs)
                              + " (set the config to match, e.g. model.anchors=null takes the "
                                "checkpoint's anchors)")
    return replace(config, model=replace(ours, anchors=theirs.anchors)), payload["model"]
