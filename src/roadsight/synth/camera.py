"""The pinhole camera of the synthetic world, with KITTI's geometry by default.

Camera coordinates follow KITTI's rectified camera: x right, y down, z forward, metres. The
camera is level (no pitch or roll, as KITTI's rectified cam 2 is nearly), so every image row
below the horizon sees the road at one depth — the ground renderer relies on that. Pixel
centres sit at integer coordinates, so a labelled box ``x1..x2`` spans pixel columns
``x1..x2`` inclusive, the way KITTI's boxes end at 1241 for a 1242-wide image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.core.errors import RoadsightError

# KITTI object benchmark, calib/000000.txt (P2): the values the issue asks for by default.
KITTI_WIDTH = 1242
KITTI_HEIGHT = 375
KITTI_FOCAL = 721.5377
KITTI_CX = 609.5593
KITTI_CY = 172.854
KITTI_CAMERA_HEIGHT = 1.65  # metres above the road (KITTI's cam 2 mounting)
KITTI_BASELINE = 0.54  # metres between the stereo pairs (written into P1/P3 only)


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics plus the mounting height above the road plane."""

    width: int = KITTI_WIDTH
    height: int = KITTI_HEIGHT
    fx: float = KITTI_FOCAL
    fy: float = KITTI_FOCAL
    cx: float = KITTI_CX
    cy: float = KITTI_CY
    mount_height: float = KITTI_CAMERA_HEIGHT

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise RoadsightError(f"camera image {self.width}x{self.height} is too small")
        if self.fx <= 0 or self.fy <= 0:
            raise RoadsightError(f"focal length must be positive, got {self.fx}, {self.fy}")
        if not 0 < self.cy < self.height:
            raise RoadsightError("the principal point must lie inside the image (level camera)")

    @classmethod
    def kitti(cls, width: int | None = None, height: int | None = None,
              focal: float | None = None) -> Camera:
        """KITTI's camera, optionally resized: the principal point scales with the image."""
        w = width or KITTI_WIDTH
        h = height or KITTI_HEIGHT
        f = focal if focal is not None else KITTI_FOCAL * w / KITTI_WIDTH
        return cls(width=w, height=h, fx=f, fy=f, cx=KITTI_CX * w / KITTI_WIDTH,
                   cy=KITTI_CY * h / KITTI_HEIGHT)

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def projection(self, baseline: float = 0.0) -> np.ndarray:
        """3x4 projection ``K [I | t]`` of a camera ``baseline`` metres to the right.

        The rendered image is camera 2 and labels are in its own frame, so ``P2 = K [I | 0]``.
        """
        P = np.zeros((3, 4))
        P[:, :3] = self.K
        P[0, 3] = -self.fx * baseline
        return P

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) camera points (z > 0) -> (N, 2) pixel coordinates."""
        z = points[:, 2]
        return np.stack([self.fx * points[:, 0] / z + self.cx,
                         self.fy * points[:, 1] / z + self.cy], axis=1)

    @property
    def horizon_row(self) -> float:
        """Image row of the horizon of the road plane (level camera)."""
        return self.cy
