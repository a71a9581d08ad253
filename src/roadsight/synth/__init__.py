"""The procedural driving world: KITTI object, KITTI tracking and Udacity data made offline.

Layers, bottom up: ``camera`` (KITTI's pinhole geometry), ``road`` (centreline and
cross-section), ``mesh``/``shapes``/``scenery`` (low-poly road users and clutter),
``raster``/``ground``/``render`` (z-buffered numpy renderer, road plane, sensor model),
``scene``/``layout`` (who stands where), ``labels`` (boxes, truncation, occlusion, DontCare
from the render), and the writers ``object_set``, ``tracking_set``, ``steering_set``.
``drive_world.SteeringWorld`` is the closed-loop API for steering models. No torch here.
"""
