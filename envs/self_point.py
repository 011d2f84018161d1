"""The tracked point (p_self): a surface point fixed to a limb, seen by the head camera.

A user marks a point by clicking on the image, that is on the visible surface, and an
image-based tracker follows that surface point, on the limb around the site: its body or the
body next to it in the chain (at the wrist site the forearm shows, at the elbow the upper
arm). The site itself lies inside the limb and moves differently in the image (by ~1 px a
frame when the forearm turns about its axis). Where the ray to the site meets another body
first (the site is hidden) or nothing, the site is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from dije_gym.camera import world_to_camera
from dije_gym.envs.ground_truth import GroundTruthCamera

# Geom groups the camera renders (MuJoCo's default visual flags: 0, 1, 2; collision geoms
# are in group 3), for the ray that finds the surface seen at the site's pixel.
RENDERED_GROUPS = np.array([1, 1, 1, 0, 0, 0], np.uint8)


@dataclass(frozen=True)
class SelfPoint:
    """A point ``local`` (3,) m in the frame of body ``body``."""

    body: int
    local: np.ndarray

    @classmethod
    def at_site(cls, model: mujoco.MjModel, data: mujoco.MjData, site: str, camera_id: int) -> SelfPoint:
        """The surface point the camera sees at ``site``'s pixel, fixed to the limb it lies on."""
        site_id = model.site(site).id
        body = int(model.site_bodyid[site_id])
        point = data.site_xpos[site_id].copy()
        cam_pos = data.cam_xpos[camera_id]
        geom = np.zeros(1, np.int32)
        head = int(model.cam_bodyid[camera_id])
        x = mujoco.mj_ray(model, data, cam_pos, point - cam_pos, RENDERED_GROUPS, 1, head, geom)
        hit = int(model.geom_bodyid[geom[0]]) if x >= 0 else -1
        limb = (body, int(model.body_parentid[body]))  # the site's body and its parent
        if hit >= 0 and (hit in limb or int(model.body_parentid[hit]) == body):
            body, point = hit, cam_pos + x * (point - cam_pos)
        return cls(body, data.xmat[body].reshape(3, 3).T @ (point - data.xpos[body]))

    def world(self, data: mujoco.MjData) -> np.ndarray:
        """World position (3,) m."""
        return data.xpos[self.body] + data.xmat[self.body].reshape(3, 3) @ self.local

    def pixel(self, camera: GroundTruthCamera, data: mujoco.MjData) -> np.ndarray:
        """Pixel (u, v) float64 in ``camera``."""
        uv, _ = camera.project_world(self.world(data), data)
        return uv

    def jacobian(self, camera: GroundTruthCamera, data: mujoco.MjData, dof_idx: np.ndarray) -> np.ndarray:
        """Exact image Jacobian (2, Nj) px/rad with respect to the dofs ``dof_idx``."""
        cam_pos, mat = camera.camera_pose(data)
        point_cam = world_to_camera(self.world(data)[None], cam_pos, mat)
        return camera.jacobian(data, point_cam, np.array([self.body]), dof_idx)[0]
