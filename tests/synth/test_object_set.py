"""The object data set on disk: KITTI layout, readers accept it, deterministic from the seed."""

from __future__ import annotations

import numpy as np

from roadsight.formats.kitti_object import (
    KittiObjectRoot,
    read_calib,
    read_image,
    read_labels,
    read_split,
)
from roadsight.formats.kitti_object_stats import object_statistics
from roadsight.synth.camera import Camera
from roadsight.synth.object_set import object_frame, write_object_set

SMALL = Camera.kitti(414, 125)


def test_object_set_is_a_kitti_root_that_roadsight_reads(tmp_path):
    kitti = write_object_set(tmp_path, frames=4, seed=3, camera=SMALL)
    ids = kitti.frame_ids()
    assert ids == ["000000", "000001", "000002", "000003"]
    stats = object_statistics(KittiObjectRoot(tmp_path), verify=True)
    assert stats["frames"] == 4 and stats["image_sizes"] == {"414x125": 4}
    train, val = read_split(kitti.split_path("train")), read_split(kitti.split_path("val"))
    assert sorted(train + val) == ids and len(val) == 1
    calib = read_calib(kitti.calib_path("000000"))
    assert np.allclose(calib.P2[:, :3], SMALL.K) and np.allclose(calib.P2[:, 3], 0)
    for fid in ids:
        assert read_image(kitti.image_path(fid)).shape == (125, 414, 3)
        read_labels(kitti.label_path(fid))


def test_location_projects_through_p2_into_the_box():
    camera = Camera.kitti()
    labels = object_frame(8, 0, camera, image=False).labels
    P2 = camera.projection()
    for kind, box, loc, dims in zip(labels.type, labels.bbox, labels.location,
                                    labels.dimensions, strict=True):
        if kind == "DontCare":
            continue
        centre = np.append(loc - [0, dims[0] / 2, 0], 1.0)  # middle of the 3D box
        u, v, w = P2 @ centre
        assert box[0] - 3 <= u / w <= box[2] + 3 or box[0] == 0 or box[2] == camera.width - 1
        assert box[1] - 3 <= v / w <= box[3] + 3 or box[3] == camera.height - 1


def test_same_seed_same_frame_other_seed_other_frame():
    a = object_frame(5, 2, SMALL)
    b = object_frame(5, 2, SMALL)
    c = object_frame(6, 2, SMALL)
    assert np.array_equal(a.image, b.image) and a.labels == b.labels
    assert not np.array_equal(a.image, c.image)


def test_workers_do_not_change_the_files(tmp_path):
    one = write_object_set(tmp_path / "one", frames=3, seed=9, camera=SMALL, workers=1)
    two = write_object_set(tmp_path / "two", frames=3, seed=9, camera=SMALL, workers=2)
    for fid in one.frame_ids():
        assert one.image_path(fid).read_bytes() == two.image_path(fid).read_bytes()
        assert one.label_path(fid).read_text() == two.label_path(fid).read_text()
