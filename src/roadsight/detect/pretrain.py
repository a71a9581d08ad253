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

``data.synthetic.pretrain_candidates`` > 1 trains several pretrainings that differ only in
their seed and lets the run start from the one that scores best on the synthetic val frames
(``train.pretraining_of``). Why: 600 steps from scratch at lr 0.002 landed anywhere between Car
Moderate 9 and 41 on their own world depending on the seed, the fine-tuned detector's real
result follows (Spearman 0.94 over six ``kitti-fewshot-cpu`` runs), and choosing by synthetic
frames needs no real label (the preset's lr 0.001 narrowed the spread to 46-59 on renderer
r1's frames, 45-55 on r2's). On CPU the candidates train side by side, one process each with
this process's threads shared out: the small network uses a second thread poorly, so two
one-thread pretrainings take about the wall time of one two-thread one.
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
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


def pretraining_folder(config: DetectConfig) -> Path:
    """The cache folder of ``config``'s pretraining, keyed on its frames and its whole config."""
    digest = hashlib.sha256(dump_config(pretrain_config(config)).encode()).hexdigest()[:12]
    return cache_root() / f"pretrain-{cache_key(config.data.synthetic)}-{digest}"


def pretrained_checkpoint(config: DetectConfig, device: str = "cpu", progress: bool = True
                          ) -> Path:
    """The last checkpoint of ``config``'s synthetic pretraining, trained now if not cached."""
    from roadsight.detect.train import train

    spec = config.data.synthetic
    folder = pretraining_folder(config)
    last, done = folder / "checkpoints" / "last.pt", folder / "done"
    if done.exists():
        return last
    with _training_lock(folder, progress):
        if done.exists():  # another run trained it while this one waited
            return last
        resume = last.exists()
        if not resume:
            shutil.rmtree(folder, ignore_errors=True)
        if progress:
            print(f"synthetic pretraining, {spec.pretrain_steps} steps, into {folder} (once)",
                  flush=True)
        root = synthetic_root(spec, progress)
        train(pretrain_config(config), [root], folder, resume=resume, device=device,
              progress=progress)
        atomic_write_text(done, f"{last}\n")
    return last


@contextmanager
def _training_lock(folder: Path, progress: bool) -> Iterator[None]:
    """Hold the lock of ``folder``'s pretraining while this process trains it.

    Why: runs started together can need the same pretraining (one preset and seed in two
    terminals; two seeds whose ``pretrain_candidates`` sets overlap); without a lock both
    would train into one folder and interleave their checkpoints. The second waits and
    then takes the first's. ``filelock`` (torch's own dependency) because it releases the lock
    when its holder dies, so a killed run leaves no stale lock, only a checkpoint to resume.
    """
    from filelock import FileLock, Timeout

    folder.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(folder.with_name(folder.name + ".lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        if progress:
            print(f"waiting for another run's synthetic pretraining into {folder}", flush=True)
        lock.acquire()
    try:
        yield
    finally:
        lock.release()


def _pretrain_in_worker(config: DetectConfig, device: str, threads: int) -> Path:
    """One candidate in a worker process (top level, so that ``spawn`` can pickle it)."""
    import torch

    torch.set_num_threads(threads)
    return pretrained_checkpoint(config, device, progress=False)


def _logged_step(folder: Path) -> int:
    """The last step a running pretraining has logged (0 before its first log line)."""
    try:
        return int((folder / "metrics.csv").read_text().rsplit("\n", 2)[-2].split(",")[0])
    except (OSError, IndexError, ValueError):  # not written yet, or only its header
        return 0


def pretrained_checkpoints(configs: Sequence[DetectConfig], device: str = "cpu",
                           progress: bool = True) -> list[Path]:
    """The last checkpoints of several pretrainings, the uncached ones trained now: one at a
    time on an accelerator, with one CPU thread or under torchrun (whose ranks train each one
    together), else side by side in worker processes that share this process's threads (one
    progress bar over all of them)."""
    import torch
    from tqdm import tqdm

    from roadsight.core.distributed import launched_world

    todo = [c for c in configs if not (pretraining_folder(c) / "done").exists()]
    threads = torch.get_num_threads()
    alone = device == "cpu" and launched_world()[1] == 1
    workers = min(len(todo), threads) if alone else 1
    if workers > 1:
        import multiprocessing
        from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

        steps = todo[0].data.synthetic.pretrain_steps
        folders = [pretraining_folder(c) for c in todo]
        if progress:
            print(f"{len(todo)} synthetic pretrainings side by side, {steps} steps each, into "
                  f"{', '.join(str(f) for f in folders)} (once)", flush=True)
        spawn = multiprocessing.get_context("spawn")  # fork would copy this process's threads
        with ProcessPoolExecutor(workers, mp_context=spawn) as pool, \
                tqdm(total=steps * len(todo), desc="synthetic pretrainings", leave=False,
                     disable=not progress, dynamic_ncols=True) as bar:
            futures = [pool.submit(_pretrain_in_worker, c, device, max(1, threads // workers))
                       for c in todo]
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=5, return_when=FIRST_EXCEPTION)
                for future in finished:
                    future.result()  # a worker's error is raised here, as if trained here
                bar.n = sum(_logged_step(f) for f in folders)
                bar.refresh()
    return [pretrained_checkpoint(c, device, progress) for c in configs]


def pretraining_score(checkpoint: Path) -> float:
    """A pretraining's mean AP|R40 on the synthetic val frames at its last step (saved with
    the checkpoint by ``core.trainer``): what ``pretrain_candidates`` chooses by."""
    from roadsight.core.checkpoint import peek_checkpoint

    return float(peek_checkpoint(checkpoint)["metrics"]["map_r40"])
