"""The synthetic pretraining a preset names (``data.synthetic.pretrain_steps``), cached.

Why cached and keyed on its config: the pretraining sees only synthetic frames, so every run
of a preset on any real roots (the folds of a cross-validation, a user's next camera) shares
it; training it once is most of the compute saved. The key holds the anchors it learns
(``train`` runs their k-means before, ``detect.train.anchors_for_pretraining``), so a change to
the k-means, or ``data.synthetic.anchors_from: data`` on roots with other boxes, pretrains
again rather than reuse a head learnt on other shapes. Its config is the main run's without the
real data, copy-paste or synthetic mixing, for ``pretrain_steps`` steps, so its checkpoint
has the main run's classes, input size and backbone, and ``--init``'s checks pass. Its
post-processing is left at the defaults: it does not change training, so a preset that only
changes how boxes are selected keeps its cached pretraining (whoever scores the pretrained
model, e.g. ``detect cv --zero-shot``, applies the main config's). An
interrupted pretraining resumes exactly (core.trainer) the next time it is needed.
"""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import replace
from pathlib import Path

from roadsight.core.atomic import atomic_write_text
from roadsight.core.config import dump_config
from roadsight.detect.config import DetectConfig
from roadsight.detect.postprocess import Postprocess
from roadsight.detect.synthetic_cache import cache_key, cache_root, synthetic_root


def pretrain_config(config: DetectConfig) -> DetectConfig:
    """The synthetic-only run that ``config``'s pretraining is."""
    spec = config.data.synthetic
    augment = replace(config.data.augment,
                      copy_paste=replace(config.data.augment.copy_paste, prob=0.0))
    data = replace(config.data, synthetic=None, mix=None, augment=augment)
    return replace(config, model=replace(config.model, postprocess=Postprocess()), data=data,
                   loop=replace(config.loop, steps=spec.pretrain_steps))


def pretrained_checkpoint(config: DetectConfig, device: str = "cpu", progress: bool = True
                          ) -> Path:
    """The last checkpoint of ``config``'s synthetic pretraining, trained now if not cached."""
    from roadsight.detect.train import train

    spec = config.data.synthetic
    pre = pretrain_config(config)
    digest = hashlib.sha256(dump_config(pre).encode()).hexdigest()[:12]
    folder = cache_root() / f"pretrain-{cache_key(spec)}-{digest}"
    last, done = folder / "checkpoints" / "last.pt", folder / "done"
    if done.exists():
        return last
    resume = last.exists()
    if not resume:
        shutil.rmtree(folder, ignore_errors=True)
    if progress:
        print(f"synthetic pretraining, {spec.pretrain_steps} steps, into {folder} (once)",
              flush=True)
    root = synthetic_root(spec, progress)
    train(pre, [root], folder, resume=resume, device=device, progress=progress)
    atomic_write_text(done, f"{last}\n")
    return last
