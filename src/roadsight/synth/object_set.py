"""KITTI object data from the synthetic world: training/{image_2,label_2,calib} + ImageSets.

Frame ``i`` of seed ``s`` is drawn from its own generator ``default_rng([s, i])``, so a frame
does not depend on how many frames come before it or on how they are spread over worker
processes: ``--workers`` changes the speed, never the data.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_object import (
    Calib,
    KittiObjectRoot,
    ObjectLabels,
    random_split,
    write_calib,
    write_labels,
    write_split,
)
from roadsight.synth.camera import KITTI_BASELINE, Camera
from roadsight.synth.car_look import CAR_LOOKS
from roadsight.synth.labels import LabelRules, frame_labels, to_object_labels
from roadsight.synth.layout import street_scene
from roadsight.synth.png import write_png
from roadsight.synth.randomize import LEVELS, randomize_image, randomize_scene
from roadsight.synth.road import CameraPose
from roadsight.synth.scene import Scene
from roadsight.synth.write_behind import write_behind

VAL_FRACTION = 0.3

# KITTI's velodyne-to-camera axes (x forward, y left, z up -> x right, y down, z forward)
# with its lever arm; there is no lidar here, but tools that read the file expect it.
_VELO_TO_CAM = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27]])


def calib_for(camera: Camera) -> Calib:
    """The calib file of a synthetic frame: P2 = K [I | 0] is the camera that drew image_2."""
    return Calib(P0=camera.projection(), P1=camera.projection(KITTI_BASELINE),
                 P2=camera.projection(), P3=camera.projection(KITTI_BASELINE),
                 R0_rect=np.eye(3), Tr_velo_to_cam=_VELO_TO_CAM.copy())


@dataclass
class ObjectFrame:
    """One generated frame: the image and its label rows."""

    image: np.ndarray  # (H, W, 3) uint8
    labels: ObjectLabels
    camera: Camera | None = None  # the camera that drew it (randomised per frame at level 2+)


def object_scene(seed: int, index: int) -> tuple[Scene, CameraPose, float]:
    """The street of frame ``index`` and the camera pose (and arc length) it is seen from."""
    rng = np.random.default_rng([seed, index])
    scene, s, u = street_scene(rng, ego_lane=int(rng.integers(0, 2)))
    X, Z, psi = scene.road.pose(s, u)
    return scene, CameraPose(float(X), float(Z), float(psi + rng.normal(0, 0.02))), s


def object_frame(seed: int, index: int, camera: Camera | None = None,
                 rules: LabelRules | None = None, image: bool = True,
                 randomize: int = 0, car_look: str = "plain") -> ObjectFrame:
    """Frame ``index`` of the object data set of ``seed`` (a new street every frame).

    ``image=False`` skips shading (labels are identical; ``image`` is then None).
    ``randomize``: domain randomisation level 0..3 (``synth.randomize``; 0 draws nothing).
    ``car_look``: ``plain`` or ``detailed`` cars (``synth.car_look``; the street is the same).
    """
    camera = camera or Camera.kitti()
    scene, pose, s = object_scene(seed, index)
    if car_look == "detailed":
        scene = replace(scene, agents=[replace(a, detailed=True) for a in scene.agents])
    shuffle = np.random.default_rng([seed, index, 2]) if randomize else None
    if shuffle is not None:
        scene, camera = randomize_scene(scene, camera, randomize, shuffle)
    rng = np.random.default_rng([seed, index, 1])
    frame, drawn = scene.render(camera, pose, s, rng, image=image)
    objects, dontcare = frame_labels(frame.raster, drawn, scene, camera, pose,
                                     rules or LabelRules())
    labels = to_object_labels(objects, dontcare)
    pixels = frame.image
    if shuffle is not None and pixels is not None:
        pixels = randomize_image(pixels, labels, randomize, shuffle)
    return ObjectFrame(pixels, labels, camera)


def frame_id(index: int) -> str:
    return f"{index:06d}"


def _write_frame(kitti: KittiObjectRoot, index: int, frame: ObjectFrame, camera: Camera) -> None:
    fid = frame_id(index)
    write_png(kitti.image_path(fid), frame.image)
    write_labels(kitti.label_path(fid), frame.labels)
    write_calib(kitti.calib_path(fid), calib_for(frame.camera or camera))


def _write_one(job: tuple[Path, int, int, Camera, int, str]) -> int:
    out, seed, index, camera, randomize, car_look = job
    _write_frame(KittiObjectRoot(out), index,
                 object_frame(seed, index, camera, randomize=randomize, car_look=car_look),
                 camera)
    return index


def _write_in_process(jobs: list[tuple[Path, int, int, Camera, int, str]]) -> Iterator[int]:
    """One process: render frame i + 1 while a writer thread compresses and writes frame i."""
    def frames():
        for out, seed, index, camera, randomize, car_look in jobs:
            yield out, index, object_frame(seed, index, camera, randomize=randomize,
                                           car_look=car_look), camera

    for _, index, _, _ in write_behind(
            frames(), lambda job: _write_frame(KittiObjectRoot(job[0]), *job[1:])):
        yield index


def _map(jobs: list, workers: int, desc: str) -> Iterator:
    if workers <= 1:
        yield from tqdm(_write_in_process(jobs), total=len(jobs), desc=desc, unit="frame")
        return
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield from tqdm(pool.imap_unordered(_write_one, jobs, chunksize=4), total=len(jobs),
                        desc=desc, unit="frame")


def write_object_set(out: str | Path, frames: int, seed: int, camera: Camera | None = None,
                     workers: int = 1, randomize: int = 0, car_look: str = "plain"
                     ) -> KittiObjectRoot:
    """Write ``frames`` frames as a KITTI object root under ``out`` with a 70/30 split;
    ``randomize`` is the domain randomisation level (``synth.randomize``), ``car_look`` the
    cars' (``synth.car_look``)."""
    if frames < 1:
        raise RoadsightError(f"--frames must be at least 1, not {frames}")
    if randomize not in LEVELS:
        raise RoadsightError(f"--randomize must be 0..3, not {randomize}")
    if car_look not in CAR_LOOKS:
        raise RoadsightError(f"--car-look must be one of {', '.join(CAR_LOOKS)}, not "
                             f"{car_look!r}")
    if workers < 1:
        raise RoadsightError(f"--workers must be at least 1, not {workers}")
    camera = camera or Camera.kitti()
    root = Path(out)
    (root / "training").mkdir(parents=True, exist_ok=True)
    kitti = KittiObjectRoot(root)
    for folder in (kitti.image_dir, kitti.label_dir, kitti.calib_dir):
        folder.mkdir(parents=True, exist_ok=True)
    jobs = [(root, seed, i, camera, randomize, car_look) for i in range(frames)]
    for _ in _map(jobs, workers, "synth object"):
        pass
    ids = [frame_id(i) for i in range(frames)]
    train, val = random_split(ids, VAL_FRACTION, seed) if frames >= 2 else (ids, [])
    write_split(kitti.split_path("train"), train)
    write_split(kitti.split_path("val"), val)
    return kitti
