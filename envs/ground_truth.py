"""Exact per-pixel ground truth of a MuJoCo camera frame: depth, labels, dense image Jacobian
and optical flow, computed from the simulation alone.

- Dense Jacobian: each robot/tool pixel is back-projected with its depth to the 3D point P on
  its body b; P's velocity Jacobian is ``jacp(b) + omega_j x (P - x_b)`` per joint column j,
  restricted to the active joints' dofs, times the projection's 2x3 derivative. Vectorised over
  pixels: MuJoCo is asked for one Jacobian per body, not per pixel.
- Flow (docs/conventions.md, at frame-k pixels): each pixel's body-fixed point is carried
  back to its body's pose at frame k-1 and projected; flow = x_k - x_{k-1}. A pixel is valid
  when the point was in the image at k-1 and visible there (the k-1 render shows the same body
  at a matching depth there).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from dije_gym.camera import PinholeCamera, world_to_camera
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
        joint moves the camera too (the neck), the camera's own velocity is subtracted. Per
        body, in the camera frame (camera at the origin), the relative velocity of a point P is
        ``(v_b - w_b x x_b - v_c) + (w_b - w_c) x P``: two (3, Nj) terms per body, gathered
        per pixel.
        """
        cam_pos, mat = self.camera_pose(data)
        nj = len(dofs)
        mujoco.mj_jac(self.model, data, self._jacp, self._jacr, cam_pos, self._camera_body)
        cam_lin, cam_ang = mat.T @ self._jacp[:, dofs], mat.T @ self._jacr[:, dofs]
        offset = np.zeros((self.model.nbody, 3, nj))
        spin = np.zeros((self.model.nbody, 3, nj))
        origins = world_to_camera(data.xpos, cam_pos, mat)
        for b in np.flatnonzero(np.bincount(body_id, minlength=self.model.nbody)):
            mujoco.mj_jacBody(self.model, data, self._jacp, self._jacr, int(b))
            lin, ang = mat.T @ self._jacp[:, dofs], mat.T @ self._jacr[:, dofs]
            offset[b] = lin - np.cross(ang.T, origins[b]).T - cam_lin
            spin[b] = ang - cam_ang
        a, w = offset.astype(np.float32)[body_id], spin.astype(np.float32)[body_id]  # (n, 3, Nj)
        p = points_cam.astype(np.float32)
        x, y, z = p[:, 0:1], p[:, 1:2], p[:, 2:3]
        dx = a[:, 0] + w[:, 1] * z - w[:, 2] * y
        dy = a[:, 1] + w[:, 2] * x - w[:, 0] * z
        dz = a[:, 2] + w[:, 0] * y - w[:, 1] * x
        f = np.float32(self.camera.focal)
        inv_depth = -1.0 / z
        out = np.empty((len(body_id), 2, nj), np.float32)
        out[:, 0] = f * inv_depth * (dx + x * inv_depth * dz)
        out[:, 1] = -f * inv_depth * (dy + y * inv_depth * dz)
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

        # Pixels on bodies that did not move, seen by a camera that did not move, stay put:
        # valid where the previous frame saw the same body at the same depth there.
        tol = OCCLUSION_TOL_M + OCCLUSION_TOL_REL * depth
        flow_valid = has_geom & (prev_body_id == body_id) & (np.abs(prev_depth - depth) <= tol)
        flow = np.zeros((height, width, 2), np.float32)

        # The others: carry each pixel's body-fixed point to its body's previous pose, composed
        # per body as one camera-to-previous-camera transform M_b P + t_b.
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
        if carry.any():
            to_prev = prev_cam_mat.T @ rot_rel @ cam_mat  # (nbody, 3, 3)
            offset = (np.einsum("bij,j->bi", rot_rel, cam_pos) + shift - prev_cam_pos) @ prev_cam_mat
            ids = body_id[carry]
            pc = self.camera.unproject(self.u[carry], self.v[carry], depth[carry].astype(np.float64))
            pc_prev = np.einsum("nij,nj->ni", to_prev[ids], pc) + offset[ids]
            uv, z = self.camera.project(pc_prev)
            col, row = np.rint(uv[:, 0]).astype(np.intp), np.rint(uv[:, 1]).astype(np.intp)
            inside = (col >= 0) & (col < width) & (row >= 0) & (row < height) & (z > 0)
            col, row = np.clip(col, 0, width - 1), np.clip(row, 0, height - 1)
            visible = (prev_body_id[row, col] == ids) & (
                np.abs(prev_depth[row, col] - z) <= OCCLUSION_TOL_M + OCCLUSION_TOL_REL * z
            )
            ok = inside & visible
            flow_valid[carry] = ok
            moved = np.stack([self.u[carry], self.v[carry]], axis=-1) - uv
            flow[carry] = np.where(ok[:, None], moved, 0.0)
        depth_out = np.where(has_geom, depth, np.inf).astype(np.float32)
        return GroundTruth(depth_out, labels, body_id, jac, flow, flow_valid)
