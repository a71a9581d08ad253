"""Labels from the render: boxes, truncation, occlusion and DontCare regions, as KITTI does.

- The 2D box is the tight bound of the object's pixels when it is drawn alone (amodal, like
  KITTI's annotators' boxes), clipped to the image: pixel columns/rows ``x1..x2``, ``y1..y2``
  inclusive, so KITTI's ``y2 - y1`` height is one less than the rows covered. KITTI's own car
  boxes are the image box of the projected 3D box (to within 1 % on the 40 real frames in
  ``shared/data``), which a car's tapered cabin does not fill: the silhouette box is about
  0.95 x 0.90 of it. Labelling that way was measured (2026-12-24, ``kitti-fewshot-cpu``):
  zero-shot boxes got the real boxes' height, but fine-tuned out of fold Car Moderate fell
  from 32.85 / 37.59 to 20.36 / 28.44 (seeds 0 / 1), so the silhouette stays.
- Truncation is the share of the unclipped box (projected corners of its faces, before
  clipping to the image) that lies outside the image.
- Occlusion level from the hidden share of its alone pixels: < 0.1 -> 0, < 0.5 -> 1, else 2.
- Objects under ``min_height`` px or farther than ``max_distance`` m, and members of a dense
  crowd, become DontCare regions; touching DontCare regions merge into one.
- Objects with almost nothing visible are left out (nobody could have labelled them).
- The pixel thresholds are KITTI's full-resolution pixels, scaled to the rendered image's
  height: an annotator labels what they see in a 375-row frame, so a frame rendered at half
  KITTI's size labels the same objects. Unscaled, a 188-row frame turned every car under 40 px
  of KITTI's (farther than ~27 m) into DontCare, and a detector pretrained on it never learnt
  the 25-40 px cars that KITTI's Moderate scores.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from roadsight.formats.kitti_object import ObjectLabels
from roadsight.synth.camera import KITTI_HEIGHT, Camera
from roadsight.synth.raster import Raster
from roadsight.synth.road import CameraPose, wrap_angle
from roadsight.synth.scene import Agent, Scene


@dataclass(frozen=True)
class LabelRules:
    """Thresholds that decide what gets a label (KITTI's annotation practice)."""

    min_height: float = 20.0  # px of a KITTI-sized frame: smaller objects become DontCare
    max_distance: float = 80.0  # m: farther objects become DontCare
    min_visible_pixels: int = 12  # of a KITTI-sized frame: fewer visible, not labelled at all
    min_visible_share: float = 0.08  # smaller visible share of its alone pixels: not labelled

    def for_camera(self, camera: Camera) -> LabelRules:
        """These rules in ``camera``'s pixels (heights scale with its rows, areas squared)."""
        scale = camera.height / KITTI_HEIGHT
        return replace(self, min_height=self.min_height * scale,
                       min_visible_pixels=max(1, round(self.min_visible_pixels * scale ** 2)))


@dataclass
class LabelledObject:
    """One labelled road user in one frame (camera coordinates, KITTI conventions)."""

    cls: str
    truncated: float
    occluded: int
    hidden: float  # hidden share of its alone pixels
    alpha: float
    box: tuple[float, float, float, float]
    dims: tuple[float, float, float]
    location: tuple[float, float, float]
    rotation_y: float
    track_id: int
    agent: Agent


def occlusion_level(hidden: float) -> int:
    """KITTI occlusion level of a hidden pixel share."""
    return 0 if hidden < 0.1 else (1 if hidden < 0.5 else 2)


def truncation(extent: tuple[float, float, float, float], camera: Camera) -> float:
    """Share of the unclipped box outside the image (pixel centres at integer coordinates)."""
    x1, y1, x2, y2 = extent
    area = max(x2 - x1, 1e-6) * max(y2 - y1, 1e-6)
    ix = max(0.0, min(x2, camera.width - 0.5) - max(x1, -0.5))
    iy = max(0.0, min(y2, camera.height - 0.5) - max(y1, -0.5))
    return float(np.clip(1.0 - ix * iy / area, 0.0, 1.0))


def _merge(boxes: list[tuple[float, float, float, float]]) -> list[tuple[float, ...]]:
    """Union of boxes that overlap, repeated until none do."""
    out = [list(b) for b in boxes]
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                if a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]:
                    out[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return [tuple(float(v) for v in b) for b in out]


def frame_labels(raster: Raster, agents: list[Agent], scene: Scene, camera: Camera,
                 pose: CameraPose, rules: LabelRules | None = None
                 ) -> tuple[list[LabelledObject], list[tuple[float, float, float, float]]]:
    """Labelled objects and DontCare boxes of one rendered frame (layer i = agents[i])."""
    rules = (rules or LabelRules()).for_camera(camera)
    objects: list[LabelledObject] = []
    dontcare: list[tuple[float, float, float, float]] = []
    crowds: dict[int, list[tuple[float, float, float, float]]] = {}
    for i, agent in enumerate(agents):
        cov = raster.coverage.get(i)
        if cov is None or cov.alone_box is None or cov.alone_pixels == 0:
            continue
        visible = cov.visible_pixels
        if visible < rules.min_visible_pixels or visible < rules.min_visible_share * (
                cov.alone_pixels):
            continue
        box = tuple(float(v) for v in cov.alone_box)
        loc, ry = scene.agent_pose_in_camera(agent, camera, pose)
        if agent.group >= 0:
            crowds.setdefault(agent.group, []).append(box)
            continue
        if box[3] - box[1] < rules.min_height or float(np.linalg.norm(loc)) > rules.max_distance:
            dontcare.append(box)
            continue
        hidden = 1.0 - visible / cov.alone_pixels
        alpha = float(wrap_angle(ry - np.arctan2(loc[0], loc[2])))
        objects.append(LabelledObject(
            cls=agent.cls, truncated=round(truncation(cov.extent, camera), 2),
            occluded=occlusion_level(hidden), hidden=hidden, alpha=round(alpha, 2), box=box,
            dims=tuple(round(float(d), 2) for d in agent.dims),
            location=tuple(round(float(v), 2) for v in loc), rotation_y=round(ry, 2),
            track_id=agent.track_id, agent=agent))
    for boxes in crowds.values():
        b = np.array(boxes)
        dontcare.append((float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()),
                         float(b[:, 3].max())))
    return objects, _merge(dontcare)


def to_object_labels(objects: list[LabelledObject],
                     dontcare: list[tuple[float, float, float, float]]) -> ObjectLabels:
    """The label_2 rows of a frame: objects, then DontCare rows with KITTI's placeholders."""
    rows = [(o.cls, o.truncated, o.occluded, o.alpha, *o.box, *o.dims, *o.location, o.rotation_y)
            for o in objects]
    rows += [("DontCare", -1, -1, -10, *b, -1, -1, -1, -1000, -1000, -1000, -10) for b in dontcare]
    return ObjectLabels.from_rows(rows) if rows else ObjectLabels.empty()
