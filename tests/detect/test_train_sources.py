"""Training on several roots (``--data`` repeated, ``--mix``), one without split files, and on
synthetic frames a config names (rendered and pretrained once, then taken from the cache)."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.config import apply_overrides
from roadsight.detect.config import DetectConfig
from roadsight.detect.train import train, training_roots

TINY_RUN = ["loop.steps=2", "loop.log_every=1", "loop.checkpoint_every=2", "loop.eval_every=0",
            "optim.batch_size=4", "data.val_max_frames=2"]


def test_two_roots_one_without_split_files(tiny_kitti, tiny_config, tmp_path,
                                           kitti_root_factory) -> None:
    bare = kitti_root_factory(tmp_path / "bare", 3, seed=4)
    shutil.rmtree(bare / "ImageSets")
    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()),
                             [*TINY_RUN, "data.mix=[3,1]"])
    result, _ = train(config, [tiny_kitti, bare], tmp_path / "run", progress=False)
    saved = load_checkpoint(result.last_path, "detect")["config"]
    assert saved["data"]["mix"] == [3, 1] and result.step == 2


def test_synthetic_data_is_rendered_and_pretrained_once(tiny_kitti, tiny_config, tmp_path,
                                                        monkeypatch, kitti_root_factory) -> None:
    import roadsight.synth.object_set as object_set

    monkeypatch.setenv("ROADSIGHT_CACHE", str(tmp_path / "cache"))
    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()), [
        *TINY_RUN, "data.synthetic={frames: 3, seed: 1, randomize: 1, width: 192, height: 96, "
                   "share: 0.5, pretrain_steps: 1}"])
    roots, weights = training_roots(config, [tiny_kitti], progress=False)
    assert roots[1] == tiny_kitti and weights.tolist() == [0.5, 0.5]
    assert "3f-seed1-rand1-192x96" in roots[0].name
    assert len(list((roots[0] / "training" / "image_2").glob("*.png"))) == 3
    train(config, [tiny_kitti], tmp_path / "one", progress=False)
    pretrained = list((tmp_path / "cache").glob("pretrain-*/checkpoints/last.pt"))
    assert len(pretrained) == 1 and load_checkpoint(pretrained[0])["step"] == 1

    def no_render(*args, **kwargs):
        raise AssertionError("rendered again")

    monkeypatch.setattr(object_set, "write_object_set", no_render)
    before = pretrained[0].stat().st_mtime_ns
    other = kitti_root_factory(tmp_path / "other", 3, seed=9)
    train(config, [other], tmp_path / "two", progress=False)  # another real root: same cache
    assert pretrained[0].stat().st_mtime_ns == before
    # Post-processing does not change training: a config that only changes it keeps the cache.
    boxes = apply_overrides(config, ["model.postprocess.box_voting=0.5",
                                     "model.postprocess.test_time_flip=true"])
    train(boxes, [other], tmp_path / "three", progress=False)
    assert list((tmp_path / "cache").glob("pretrain-*/checkpoints/last.pt")) == pretrained
    assert pretrained[0].stat().st_mtime_ns == before


def test_share_of_one_is_refused(tiny_kitti, tiny_config) -> None:
    from roadsight.core.errors import ConfigError

    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()),
                             ["data.synthetic={share: 1.0}"])
    with pytest.raises(ConfigError, match="share"):
        training_roots(config, [tiny_kitti])


def test_anchors_from_data_are_the_real_roots_kmeans_and_the_pretraining_learns_them(
        tiny_kitti, tiny_config, tmp_path, monkeypatch) -> None:
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.train import kmeans_anchors

    monkeypatch.setenv("ROADSIGHT_CACHE", str(tmp_path / "cache"))
    synthetic = ("data.synthetic={frames: 8, seed: 1, randomize: 1, width: 192, height: 96, "
                 "share: 0.5, pretrain_steps: 1, anchors_from: %s}")
    model = tiny_config(anchors="null", anchors_k=2)
    base = dataclasses.replace(DetectConfig(), model=model)
    real = DetectionFrames(tiny_kitti, model.classes, model.input_size, split="train")
    _, expected = kmeans_anchors(real, 2, seed=0)
    anchors = {}
    for source in ("all", "data"):
        config = apply_overrides(base, [*TINY_RUN, synthetic % source])
        _, used = train(config, [tiny_kitti], tmp_path / source, progress=False)
        anchors[source] = used.model.anchors
    assert np.allclose(anchors["data"], expected, atol=0.01)
    assert not np.allclose(anchors["all"], anchors["data"], atol=0.5)  # the synthetic ones
    # Each pretraining was trained with its run's anchors (two cache entries, one per set).
    pretrained = sorted((tmp_path / "cache").glob("pretrain-*/checkpoints/last.pt"))
    saved = [load_checkpoint(p)["config"]["model"]["anchors"] for p in pretrained]
    assert sorted(map(str, saved)) == sorted(map(str, anchors.values()))


def test_a_pretraining_is_cached_under_its_anchors_and_not_reused_for_others(
        tiny_kitti, tiny_config, tmp_path, monkeypatch) -> None:
    import roadsight.detect.anchors as anchors_module
    import roadsight.detect.train as train_module

    monkeypatch.setenv("ROADSIGHT_CACHE", str(tmp_path / "cache"))
    config = apply_overrides(
        dataclasses.replace(DetectConfig(), model=tiny_config(anchors="null", anchors_k=2)),
        [*TINY_RUN, "data.synthetic={frames: 8, seed: 1, randomize: 1, width: 192, "
                    "height: 96, share: 0.5, pretrain_steps: 1}"])
    _, first = train(config, [tiny_kitti], tmp_path / "a", progress=False)
    train(config, [tiny_kitti], tmp_path / "b", progress=False)
    folders = [p for p in (tmp_path / "cache").glob("pretrain-*") if p.is_dir()]  # not locks
    assert len(folders) == 1  # reused by the same run
    # A k-means that finds other shapes for the same labels (as a change to it would) must
    # pretrain anew: a pretraining learnt on the old anchors does not fit the new ones.
    monkeypatch.setattr(train_module, "anchors_kmeans",
                        lambda *a, **k: 1.5 * anchors_module.anchors_kmeans(*a, **k))
    _, second = train(config, [tiny_kitti], tmp_path / "c", progress=False)
    pretrained = sorted((tmp_path / "cache").glob("pretrain-*/checkpoints/last.pt"))
    assert len(pretrained) == 2
    assert np.allclose(second.model.anchors, 1.5 * np.array(first.model.anchors), atol=0.02)
    saved = sorted(str(load_checkpoint(p)["config"]["model"]["anchors"]) for p in pretrained)
    assert saved == sorted([str(first.model.anchors), str(second.model.anchors)])


def test_unknown_anchors_from_is_refused(tiny_config) -> None:
    from roadsight.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"anchors_from: 'real' is not one of \['all', 'data'\]"):
        apply_overrides(DetectConfig(), ["data.synthetic={anchors_from: real}"])


def test_pretrain_candidates_start_the_run_from_the_best_on_synthetic_val(
        tiny_kitti, tiny_config, tmp_path, monkeypatch) -> None:
    import torch

    import roadsight.detect.init as init_module
    import roadsight.detect.train as train_module
    from roadsight.detect.train import detection_frames, pretraining_of

    monkeypatch.setenv("ROADSIGHT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(torch, "get_num_threads", lambda: 2)  # side by side, on any machine
    config = apply_overrides(
        dataclasses.replace(DetectConfig(), model=tiny_config(anchors="null", anchors_k=2)),
        [*TINY_RUN, "seed=3", "data.synthetic={frames: 8, seed: 1, randomize: 1, width: 192, "
                              "height: 96, share: 0.5, pretrain_steps: 1, "
                              "pretrain_candidates: 2}"])
    roots, _ = training_roots(config, [tiny_kitti], progress=False)
    frames = [detection_frames(config, root, "train") for root in roots]

    def seed_of(path):
        return load_checkpoint(path)["config"]["seed"]

    for favoured in (3, 4):  # the run's own pretraining, then the next seed's
        monkeypatch.setattr(train_module, "pretraining_score",
                            lambda path, f=favoured: float(seed_of(path) == f))
        chosen, checkpoint = pretraining_of(config, frames, progress=False)
        assert seed_of(checkpoint) == favoured
        assert chosen.seed == 3  # the run keeps its seed, and takes the chosen one's anchors
        assert chosen.model.anchors == load_checkpoint(checkpoint)["config"]["model"]["anchors"]
    pretrained = sorted((tmp_path / "cache").glob("pretrain-*/checkpoints/last.pt"))
    assert len(pretrained) == 2  # trained once each (in worker processes), then reused
    started_from = []

    def init_weights(config, path):
        started_from.append(path)
        return init_module.init_weights(config, path)

    monkeypatch.setattr(train_module, "init_weights", init_weights)
    _, run = train(config, [tiny_kitti], tmp_path / "run", progress=False)
    assert [seed_of(p) for p in started_from] == [4]
    assert run.model.anchors == chosen.model.anchors


def test_pretrain_candidates_need_a_pretraining() -> None:
    from roadsight.core.errors import ConfigError
    from roadsight.detect.config import check_detect_config

    with pytest.raises(ConfigError, match=r"pretrain_candidates: 2 pretrainings to choose from, "
                                           r"but data\.synthetic\.pretrain_steps is 0"):
        check_detect_config(apply_overrides(
            DetectConfig(), ["data.synthetic={pretrain_steps: 0, pretrain_candidates: 2}"]))
    with pytest.raises(ConfigError, match="pretrain_candidates: 0 is out of range"):
        check_detect_config(apply_overrides(
            DetectConfig(), ["data.synthetic={pretrain_steps: 5, pretrain_candidates: 0}"]))


def test_a_second_run_waits_for_the_pretraining_another_is_training_and_reuses_it(
        tiny_config, tmp_path, monkeypatch, capsys) -> None:
    import threading
    import time

    from filelock import FileLock

    import roadsight.detect.train as train_module
    from roadsight.detect.pretrain import pretrained_checkpoint, pretraining_folder

    monkeypatch.setenv("ROADSIGHT_CACHE", str(tmp_path / "cache"))
    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()), [
        *TINY_RUN, "data.synthetic={frames: 3, seed: 1, randomize: 1, width: 192, height: 96, "
                   "share: 0.5, pretrain_steps: 1}"])

    def no_train(*args, **kwargs):
        raise AssertionError("trained the pretraining another run is training")

    monkeypatch.setattr(train_module, "train", no_train)
    folder = pretraining_folder(config)
    folder.parent.mkdir(parents=True)
    other_run = FileLock(folder.with_name(folder.name + ".lock"))
    other_run.acquire()  # another run is training this pretraining
    result: list = []
    waiter = threading.Thread(target=lambda: result.append(pretrained_checkpoint(config)))
    waiter.start()
    printed = ""
    deadline = time.monotonic() + 60
    while "waiting for another run's" not in printed and waiter.is_alive():
        assert time.monotonic() < deadline, printed
        time.sleep(0.05)
        printed += capsys.readouterr().out
    assert waiter.is_alive(), "did not wait for the other run"
    (folder / "checkpoints").mkdir(parents=True)  # the other run finishes and lets go
    (folder / "checkpoints" / "last.pt").write_bytes(b"weights")
    (folder / "done").write_text("done\n")
    other_run.release()
    waiter.join(60)
    assert result == [folder / "checkpoints" / "last.pt"]
