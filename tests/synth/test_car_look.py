"""The detailed car look: inside its label box, only the cars change, seeded like the rest."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.synth.camera import Camera
from roadsight.synth.mesh import GLOSS
from roadsight.synth.object_set import object_frame, write_object_set
from roadsight.synth.shapes import DIMENSIONS, N_VARIANTS, prototype

SMALL = Camera.kitti(414, 125)


@pytest.mark.parametrize("variant", range(N_VARIANTS))
def test_detailed_car_stays_inside_its_label_box(variant) -> None:
    h, w, ln = DIMENSIONS["Car"][0]
    mesh = prototype("Car", variant, 0, True)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert lo[0] >= -ln / 2 and hi[0] <= ln / 2
    assert lo[1] >= -h - 1e-9 and hi[1] <= 0
    assert lo[2] >= -w / 2 and hi[2] <= w / 2
    assert (mesh.kind == GLOSS).any() and mesh.n_faces > 2 * prototype("Car", variant, 0).n_faces


def test_detailed_look_changes_car_pixels_only() -> None:
    """Same street, same labels' classes; pixels differ inside car boxes, nowhere far from one."""
    plain = object_frame(3, 1, SMALL)
    detailed = object_frame(3, 1, SMALL, car_look="detailed")
    assert list(plain.labels.type) == list(detailed.labels.type)
    cars = plain.labels.type == "Car"
    assert cars.any()
    # The boxes move by at most a few pixels (a narrower body, the same wheels).
    assert np.abs(plain.labels.bbox[cars] - detailed.labels.bbox[cars]).max() <= 4
    diff = np.abs(plain.image.astype(int) - detailed.image).max(axis=2) > 0
    for x1, y1, x2, y2 in plain.labels.bbox[cars].astype(int):
        assert diff[y1:y2 + 1, x1:x2 + 1].mean() > 0.2
    # Outside every labelled box and DontCare region (3 px for the lens blur): not one pixel.
    near = np.zeros(plain.image.shape[:2], bool)
    for x1, y1, x2, y2 in plain.labels.bbox.astype(int):
        near[max(y1 - 3, 0):y2 + 4, max(x1 - 3, 0):x2 + 4] = True
    assert not diff[~near].any()


def test_detailed_look_is_seeded(tmp_path) -> None:
    one = write_object_set(tmp_path / "one", 2, 5, SMALL, randomize=2, car_look="detailed")
    two = write_object_set(tmp_path / "two", 2, 5, SMALL, workers=2, randomize=2,
                           car_look="detailed")
    for fid in ("000000", "000001"):
        assert one.image_path(fid).read_bytes() == two.image_path(fid).read_bytes()


def test_unknown_car_look_is_refused(tmp_path) -> None:
    with pytest.raises(RoadsightError, match="--car-look must be one of plain, detailed"):
        write_object_set(tmp_path / "bad", 1, 0, SMALL, car_look="shiny")


def test_a_preset_caches_detailed_cars_apart_and_plain_ones_where_they_were() -> None:
    from roadsight.detect.config import SyntheticData
    from roadsight.detect.synthetic_cache import cache_key

    plain = SyntheticData(frames=300, randomize=3)
    assert cache_key(plain) == "synth-object-r2-300f-seed0-rand3-624x188"
    assert cache_key(SyntheticData(frames=300, randomize=3, car_look="detailed")) == (
        "synth-object-r2-300f-seed0-rand3-624x188-cars-detailed")
