"""Exact per-pixel ground truth of a MuJoCo camera frame: depth, labels, dense image Jacobian
and optical flow, computed from the simulation alone.

- Dense Jacobian: each robot/tool pixel is back-projected with its depth to the 3D point P on
  its body b; P's velocity Jacobian is ``jacp(b) + omega_j x (P - x_b)`` per joint column j,
  restricted to the active joints' dofs, times the projection's 2x3 derivative. Vectorised over
  pixels: MuJoCo is asked for one Jacobian per body, not per pixel.
- Flow (DESIGN.md's convention, at frame-k pixels): each pixel's body-fixed point is carried
  back to its body's pose at frame k-1 and projected; flow = x_k - x_{k-1}. A pixel is valid
  when the point was in the image at k-1 and visible there (the k-1 render shows the same body
  at a matching depth there).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from dije_gym.camera import PinholeCamera, camera_to_world, world_to_camera
from dije_gym.labels import LABEL_ROBOT, LABEL_TOOL

# A pixel's k-1 depth must match the carried point's within this (m) + this fraction of depth.
OCCLUSION_TOL_M = 0.01
OCCLUSION_TOL_REL = 0.01
# A body or camera that moved less than this (m, or rotation-matrix entries) since the previous
# frame counts as still: its pixels' flow is exactly zero, and need not be carried.
STATIC_TOL = 1e-9


@dataclass
class GroundTruth:
    """Ground truth of one frame; arrays are float32 / uint8 / int32, image axes (row, column).

    Attributes:
        depth: (H, W) m along the optical axis (inf where no geometry).
        labels: (H, W) uint8, ``dije_gym.LABEL_BACKGROUND / ROBOT / TOOL / DISTRACTOR``.
        body_id: (H, W) int32 MuJoCo body id per pixel, -1 where no geometry.
        jacobian: (H, W, 2, Nj) float32 px/rad, [..., 0, :] the u row, [..., 1, :] the v row,
            columns in ``active_joints`` order; zero off the robot and tool.
        flow: (H, W, 2) float32 px, displacement since the previous frame of the point seen at
            each pixel now (it was at (u, v) - flow); zero where not valid.
        flow_valid: (H, W) bool, False where occluded at the previous frame, outside the image
            then, or no geometry.
    """

    depth: np.ndarray
    labels: np.ndarray
    body_id: np.ndarray
    jacobian: np.ndarray
    flow: np.ndarray
    flow_valid: np.ndarray


class GroundTruthCamera:
    """Computes ``GroundTruth`` for one MuJoCo camera of ``width`` x ``height`` pixels."""

    def __init__(self, model: mujoco.MjModel, camera_id: int, width: int, height: int) -> None:
        self.model = model
        self.camera_id = camera_id
        self.camera = PinholeCamera(width, height, float(model.cam_fovy[camera_id]))
        self._camera_body = int(model.cam_bodyid[camera_id])
        self.v, self.u = np.mgrid[0:height, 0:width].astype(np.float64)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def camera_pose(self, data_or_poses) -> tuple[np.ndarray, np.ndarray]:
        pos = data_or_poses.cam_xpos[self.camera_id]
        mat = data_or_poses.cam_xmat[self.camera_id].reshape(3, 3)
        return pos, mat

    def project_world(self, points: np.ndarray, data_or_poses) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 3) -> pixels (..., 2) and depths in that frame's camera."""
        pos, mat = self.camera_pose(data_or_poses)
        return self.camera.project(world_to_camera(points, pos, mat))

    def jacobian(
        self,
        data: mujoco.MjData,
        points_cam: np.ndarray,
        body_id: np.ndarray,
        dofs: np.ndarray,
    ) -> np.ndarray:
        """Image Jacobian (n, 2, Nj) px/rad of camera-frame points (n, 3) fixed to bodies (n,).

        The velocity that moves a pixel is the point's relative to the camera: when an active
        joint moves the camera too (the neck), the camera's own velocity is subtracted.
        """
        cam_pos, mat = self.camera_pose(data)
        bodies, inverse = np.unique(body_id, return_inverse=True)
        lin = np.empty((len(bodies), 3, len(dofs)))
        ang = np.empty_like(lin)
        for i, b in enumerate(bodies):
            mujoco.mj_jacBody(self.model, data, self._jacp, self._jacr, int(b))
            lin[i] = mat.T @ self._jacp[:, dofs]  # velocity of the body origin, camera frame
            ang[i] = mat.T @ self._jacr[:, dofs]
        mujoco.mj_jac(self.model, data, self._jacp, self._jacr, cam_pos, self._camera_body)
        cam_lin, cam_ang = mat.T @ self._jacp[:, dofs], mat.T @ self._jacr[:, dofs]
        arm = points_cam - world_to_camera(data.xpos[bodies], cam_pos, mat)[inverse]  # P - x_b
        w, v = ang[inverse], lin[inverse]  # (n, 3, Nj)
        p = points_cam  # P - camera origin, in the camera frame
        # relative velocity per joint: (v_b + w_b x (P - x_b)) - (v_c + w_c x (P - c))
        dx = v[:, 0] + w[:, 1] * arm[:, 2:3] - w[:, 2] * arm[:, 1:2]
        dy = v[:, 1] + w[:, 2] * arm[:, 0:1] - w[:, 0] * arm[:, 2:3]
        dz = v[:, 2] + w[:, 0] * arm[:, 1:2] - w[:, 1] * arm[:, 0:1]
        if np.any(cam_lin) or np.any(cam_ang):
            dx = dx - (cam_lin[0] + cam_ang[1] * p[:, 2:3] - cam_ang[2] * p[:, 1:2])
            dy = dy - (cam_lin[1] + cam_ang[2] * p[:, 0:1] - cam_ang[0] * p[:, 2:3])
            dz = dz - (cam_lin[2] + cam_ang[0] * p[:, 1:2] - cam_ang[1] * p[:, 0:1])
        f = self.camera.focal
        depth = -p[:, 2:3]
        out = np.empty((len(body_id), 2, len(dofs)), np.float32)
        out[:, 0] = f / depth * (dx + p[:, 0:1] / depth * dz)
        out[:, 1] = -f / depth * (dy + p[:, 1:2] / depth * dz)
        return out

    def compute(
        self,
        data: mujoco.MjData,
        depth: np.ndarray,
        body_id: np.ndarray,
        body_labels: np.ndarray,
        dofs: np.ndarray,
        prev_poses,
        prev_depth: np.ndarray,
        prev_body_id: np.ndarray,
    ) -> GroundTruth:
        height, width = depth.shape
        has_geom = body_id >= 0
        safe_id = np.maximum(body_id, 0)
        labels = np.where(has_geom, body_labels[safe_id], 0).astype(np.uint8)
        cam_pos, cam_mat = self.camera_pose(data)

        jac = np.zeros((height, width, 2, len(dofs)), np.float32)
        own = (labels == LABEL_ROBOT) | (labels == LABEL_TOOL)
        if own.any():
            pc = self.camera.unproject(self.u[own], self.v[own], depth[own].astype(np.float64))
            jac[own] = self.jacobian(data, pc, body_id[own], dofs)

        # Carry each pixel's body-fixed point to its body's pose at the previous frame. Pixels
        # on bodies that did not move, seen by a camera that did not move, stay where they are.
        rot_now = data.xmat.reshape(-1, 3, 3)
        rot_rel = prev_poses.xmat.reshape(-1, 3, 3) @ rot_now.transpose(0, 2, 1)
        shift = prev_poses.xpos - np.einsum("bij,bj->bi", rot_rel, data.xpos)
        body_moved = (np.abs(rot_rel - np.eye(3)).max(axis=(1, 2)) > STATIC_TOL) | (
            np.abs(shift).max(axis=1) > STATIC_TOL
        )
        prev_cam_pos, prev_cam_mat = self.camera_pose(prev_poses)
        camera_moved = (
            max(np.abs(prev_cam_pos - cam_pos).max(), np.abs(prev_cam_mat - cam_mat).max()) > STATIC_TOL
        )
        carry = has_geom & (body_moved[safe_id] | camera_moved)

        u_prev, v_prev, z_prev = self.u.copy(), self.v.copy(), depth.astype(np.float64)
        if carry.any():
            ids = body_id[carry]
            pc = self.camera.unproject(self.u[carry], self.v[carry], depth[carry].astype(np.float64))
            p = camera_to_world(pc, cam_pos, cam_mat)
            rot = rot_rel[ids]
            p_prev = (rot @ p[:, :, None])[:, :, 0] + shift[ids]
            uv, z = self.project_world(p_prev, prev_poses)
            u_prev[carry], v_prev[carry], z_prev[carry] = uv[:, 0], uv[:, 1], z

        col, row = np.rint(u_prev).astype(np.intp), np.rint(v_prev).astype(np.intp)
        inside = (col >= 0) & (col < width) & (row >= 0) & (row < height) & (z_prev > 0)
        col_c, row_c = np.clip(col, 0, width - 1), np.clip(row, 0, height - 1)
        visible = (prev_body_id[row_c, col_c] == body_id) & (
            np.abs(prev_depth[row_c, col_c] - z_prev) <= OCCLUSION_TOL_M + OCCLUSION_TOL_REL * z_prev
        )
        flow_valid = has_geom & inside & visible
        flow = np.zeros((height, width, 2), np.float32)
        flow[..., 0] = np.where(flow_valid, self.u - u_prev, 0.0)
        flow[..., 1] = np.where(flow_valid, self.v - v_prev, 0.0)
        depth_out = np.where(has_geom, depth, np.inf).astype(np.float32)
        return GroundTruth(depth_out, labels, body_id, jac, flow, flow_valid)
