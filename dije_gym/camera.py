"""Pinhole camera of docs/conventions.md, in plain numpy (no MuJoCo).

Camera frame as MuJoCo's: X right, Y up, the camera looks along -Z, so the depth is z = -Z.
Pixels (u, v) = (column, row) with pixel centres at integers, as OpenCV:
``u = W/2 - 0.5 + f X / z``, ``v = H/2 - 0.5 - f Y / z`` with ``f = (H/2) / tan(fovy/2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of a camera of ``width`` x ``height`` pixels and vertical field of view ``fovy``."""

    width: int
    height: int
    fovy_deg: float

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels, so the same for u and v)."""
        return 0.5 * self.height / np.tan(np.deg2rad(self.fovy_deg) / 2)

    @property
    def center(self) -> tuple[float, float]:
        return 0.5 * self.width - 0.5, 0.5 * self.height - 0.5

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (..., 3) -> pixels (..., 2) as (u, v) and depth (...)."""
        cu, cv = self.center
        depth = -points_cam[..., 2]
        scale = self.focal / depth
        uv = np.stack([cu + scale * points_cam[..., 0], cv - scale * points_cam[..., 1]], axis=-1)
        return uv, depth

    def unproject(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixels and depths -> camera-frame points (..., 3)."""
        cu, cv = self.center
        f = self.focal
        return np.stack([(u - cu) * depth / f, -(v - cv) * depth / f, -depth], axis=-1)


def world_to_camera(points: np.ndarray, cam_pos: np.ndarray, cam_mat: np.ndarray) -> np.ndarray:
    """World points (..., 3) -> camera frame; ``cam_mat`` holds the camera axes as columns."""
    return (points - cam_pos) @ cam_mat
