"""``ServoEnv``: the task logic shared by the DIJE tasks.

A servo task moves a point of the robot's body (or of a tool it holds), seen by the head
camera, onto a target pixel, with joint-angle increments of a few active joints. The
subclasses (``ReachEnv``, ...) fix the scene, the posture, the active joints and the tracked
point; everything else lives here.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from dije_gym.camera import world_to_camera
from dije_gym.envs.distractor import DISTRACTOR_MODES, Distractor, Stage
from dije_gym.envs.physics import MAX_IMAGE_SIZE, ROBOT_JOINTS, FramePoses, HumanoidPhysics
from dije_gym.envs.tools import TIP_SITE, TOOL_PREFIX, hand_site, robot_contacts, tool_path
from dije_gym.ground_truth import GroundTruth, GroundTruthCamera
from dije_gym.labels import LABEL_ROBOT, LABEL_TOOL
from dije_gym.validation import check_count, check_number, is_int
from dije_gym.viz import draw_markers

FPS = 30
N_SUBSTEPS = 10
# Joint limits are soft: a joint can overshoot its range a little under load. The observation
# bounds leave this margin (rad), and joint_delta is bounded at 1 rad/frame (30 rad/s); values
# are clipped to the bounds, which only a simulation blow-up would reach.
JOINT_MARGIN = 0.2
MAX_JOINT_DELTA = 1.0
# Joints that are not active hold their angle. A position servo alone gives way by ~1e-3 rad
# to the reaction torques of its moving neighbours, motion that no active joint explains; a
# large armature on the held dofs (kg m^2) locks them, and keeps implicitfast stable where a
# stiffer servo would not be.
HELD_ARMATURE = 1e3
# Geom groups the camera renders (MuJoCo's default visual flags: 0, 1, 2; collision geoms
# are in group 3), for the ray that finds the surface seen at the self site's pixel.
RENDERED_GROUPS = np.array([1, 1, 1, 0, 0, 0], np.uint8)
# Frames simulated from a random servo target to find where a closed chain takes the point.
TARGET_SETTLE_FRAMES = 30
TOOL_TIP_SITE = TOOL_PREFIX + TIP_SITE


def _check_size(name: str, value: Any) -> int:
    if not is_int(value):
        raise ValueError(f"{name} must be an int number of pixels in 1..{MAX_IMAGE_SIZE}, got {value!r}")
    if not 1 <= value <= MAX_IMAGE_SIZE:
        raise ValueError(f"{name} must be in 1..{MAX_IMAGE_SIZE} pixels, got {value}")
    return int(value)


class ServoEnv(gym.Env, EzPickle):
    """Base of the DIJE servo tasks; see ``ReachEnv`` for the documented interface."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    # Set by subclasses.
    scene_file: str = "scene.xml"
    default_active_joints: tuple[str, ...] = ()
    posture: dict[str, float] = {}
    default_self_site: str = ""
    default_redefine_site: str = ""
    default_tool: str | None = None
    default_tool_hand: str = "left"
    default_max_dq: float = 0.05
    default_target_joint_spread: float = 0.5
    # How far (rad) a servo target may lead the measured angle (None: no limit). Where a
    # closed chain or a tool's load stalls a joint, increments would otherwise pile up in its
    # target (wind-up) and release later in a jerk.
    max_target_lead: float | None = None
    # Frames simulated at reset before the first observation, for passive joints (a tool's
    # swivel, a sliding grip) to come to rest; and whether targets are drawn by simulating
    # (closed chains and passive joints: where the physics takes the point) rather than by
    # kinematics alone.
    settle_frames: int = 0
    simulate_targets: bool = False
    stage: Stage = Stage((0.0, 0.0), (2.0, 0.0), (1.0, 0.0))

    def __init__(
        self,
        distractor: str = "none",
        width: int = 320,
        height: int = 240,
        render_mode: str | None = None,
        active_joints: list[str] | tuple[str, ...] | None = None,
        max_dq: float | None = None,
        self_site: str | None = None,
        success_px: float | None = None,
        success_frames: int = 10,
        distance_reward_weight: float = 1.0,
        success_reward_weight: float = 1.0,
        target_margin: float = 0.1,
        target_joint_spread: float | None = None,
        reset_noise_scale: float = 0.05,
        retarget_every: int | None = None,
        redefine_self_at: int | None = None,
        redefine_self_site: str | None = None,
        shadows: bool = False,
        multisample: bool = False,
        tool: str | None = None,
        tool_hand: str | None = None,
    ) -> None:
        EzPickle.__init__(
            self,
            distractor,
            width,
            height,
            render_mode,
            active_joints,
            max_dq,
            self_site,
            success_px,
            success_frames,
            distance_reward_weight,
            success_reward_weight,
            target_margin,
            target_joint_spread,
            reset_noise_scale,
            retarget_every,
            redefine_self_at,
            redefine_self_site,
            shadows,
            multisample,
            tool,
            tool_hand,
        )
        self.width = _check_size("width", width)
        self.height = _check_size("height", height)
        if distractor not in DISTRACTOR_MODES:
            raise ValueError(
                f"unknown distractor mode {distractor!r}; valid modes: {', '.join(DISTRACTOR_MODES)}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']} or None"
            )
        if isinstance(active_joints, str):
            raise ValueError(f"active_joints must be a list of joint names, not the string {active_joints!r}")
        joints = tuple(self.default_active_joints if active_joints is None else active_joints)
        bad = [j for j in joints if j not in ROBOT_JOINTS]
        if bad:
            raise ValueError(f"unknown joints {bad} in active_joints; valid joints: {list(ROBOT_JOINTS)}")
        if not joints or len(set(joints)) != len(joints):
            raise ValueError(
                f"active_joints must be one or more distinct joints of {list(ROBOT_JOINTS)}, "
                f"got {list(joints)}"
            )
        self.render_mode = render_mode
        self.active_joints = joints
        self.max_dq = check_number(
            "max_dq", self.default_max_dq if max_dq is None else max_dq, "rad per frame"
        )
        self.success_px = (
            6.0 * self.width / 320 if success_px is None else check_number("success_px", success_px, "px")
        )
        self.success_frames = check_count("success_frames", success_frames, "frames")
        self.distance_reward_weight = check_number(
            "distance_reward_weight", distance_reward_weight, "reward per diagonal", allow_low=True
        )
        self.success_reward_weight = check_number(
            "success_reward_weight", success_reward_weight, "reward per frame", allow_low=True
        )
        self.target_margin = check_number("target_margin", target_margin, "image fraction", allow_low=True)
        if self.target_margin >= 0.5:
            raise ValueError(f"target_margin must be below 0.5 of the image, got {target_margin}")
        self.target_joint_spread = check_number(
            "target_joint_spread",
            self.default_target_joint_spread if target_joint_spread is None else target_joint_spread,
            "rad",
        )
        self.reset_noise_scale = check_number("reset_noise_scale", reset_noise_scale, "rad", allow_low=True)
        self.retarget_every = check_count("retarget_every", retarget_every, "frames", optional=True)
        self.redefine_self_at = check_count("redefine_self_at", redefine_self_at, "frames", optional=True)

        self.tool = self.default_tool if tool is None else tool
        self.tool_hand = self.default_tool_hand if tool_hand is None else tool_hand
        hand_site(self.tool_hand)  # a clear error for an unknown hand before building anything
        if self.tool is not None and self_site is None and self.default_tool is None:
            self_site = TOOL_TIP_SITE  # a user's tool on a body task: its tip is the point
        self.physics = HumanoidPhysics(
            self.scene_file,
            self.width,
            self.height,
            shadows,
            multisample,
            tool=None if self.tool is None else str(tool_path(self.tool)),
            tool_hand=self.tool_hand,
            edit=self._edit_spec,
        )
        try:
            self._bind(self_site, redefine_self_site, distractor)
            self._check_tool_clear()
        except Exception:
            self.physics.close()  # free the GL context of an env that will never exist
            raise

        nj = len(joints)
        self.dt = self.model.opt.timestep * N_SUBSTEPS
        assert abs(self.dt - 1.0 / FPS) < 1e-9, "the scene's timestep must give 30 frames/s"
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(nj,), dtype=np.float32)
        pixel_high = np.array([self.width - 1, self.height - 1], np.float32)
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (self.height, self.width, 3), np.uint8),
                "joint_pos": spaces.Box(
                    (self._range[:, 0] - JOINT_MARGIN).astype(np.float32),
                    (self._range[:, 1] + JOINT_MARGIN).astype(np.float32),
                    dtype=np.float32,
                ),
                "joint_delta": spaces.Box(-MAX_JOINT_DELTA, MAX_JOINT_DELTA, (nj,), np.float32),
                "target": spaces.Box(np.zeros(2, np.float32), pixel_high, dtype=np.float32),
                "self_point": spaces.Box(np.zeros(2, np.float32), pixel_high, dtype=np.float32),
            }
        )
        self._image: np.ndarray | None = None
        self._frame = 0
        self._closed = False

    def _bind(self, self_site: str | None, redefine_self_site: str | None, distractor: str) -> None:
        """Look up the task's names in the loaded model (raises ValueError for unknown sites)."""
        joints = self.active_joints
        self.model, self.data = self.physics.model, self.physics.data
        self.camera_name = self.physics.camera_name
        sites = self.physics.site_names()
        self.self_site = self.default_self_site if self_site is None else self_site
        self.redefine_self_site = (
            self.default_redefine_site if redefine_self_site is None else redefine_self_site
        )
        for name in (self.self_site, self.redefine_self_site):
            if name not in sites:
                raise ValueError(f"unknown site {name!r}; valid sites: {sites}")
        self._initial_self_site = self.self_site

        self._qpos_idx = self.physics.qpos_index(joints)
        self._dof_idx = self.physics.dof_index(joints)
        self._act_idx = self.physics.actuator_index(joints)
        self._range = self.physics.joint_range(joints)
        self._all_qpos = self.physics.qpos_index(ROBOT_JOINTS)
        self._all_act = self.physics.actuator_index(ROBOT_JOINTS)
        self._posture = np.array([self.posture.get(j, 0.0) for j in ROBOT_JOINTS])
        held = [j for j in ROBOT_JOINTS if j not in joints]
        self.model.dof_armature[self.physics.dof_index(held)] = HELD_ARMATURE
        self.distractor = Distractor(self.model, distractor, self.stage)
        self._gt = GroundTruthCamera(self.model, self.physics.camera_id, self.width, self.height)
        self._scratch = mujoco.MjData(self.model)

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        """A task's additions to the model before it is compiled.

        With a tool in hand, the joints that are not active are locked by joint equality
        constraints at the task posture. The large armature alone (``HELD_ARMATURE``) holds
        joints that carry no load, but a tool's weight sags them slowly (a 16 s oscillation
        with the servo's stiffness), motion that no active joint explains.
        """
        if self.tool is None:
            return
        for joint in ROBOT_JOINTS:
            if joint not in self.active_joints:
                lock = spec.add_equality()
                lock.type, lock.objtype = mujoco.mjtEq.mjEQ_JOINT, mujoco.mjtObj.mjOBJ_JOINT
                lock.name, lock.name1 = f"hold_{joint}", joint
                lock.data[:5] = [self.posture.get(joint, 0.0), 0.0, 0.0, 0.0, 0.0]

    def _set_posture(self, data: mujoco.MjData, noise: np.ndarray | None = None) -> None:
        """Task posture (plus ``noise`` on the active joints) as joint angles and servo targets."""
        qpos = self._posture.copy()
        if noise is not None:
            active = [ROBOT_JOINTS.index(j) for j in self.active_joints]
            qpos[active] = np.clip(qpos[active] + noise, self._range[:, 0], self._range[:, 1])
        data.qpos[self._all_qpos] = qpos
        data.ctrl[self._all_act] = qpos

    def _check_tool_clear(self) -> None:
        """A tool must not touch the robot (other than the hand holding it) in the task posture."""
        if self.tool is None:
            return
        data = self._scratch
        mujoco.mj_resetData(self.model, data)
        self._set_posture(data)
        mujoco.mj_forward(self.model, data)
        labels = self.physics.body_labels
        pairs = robot_contacts(self.model, data, labels == LABEL_TOOL, labels == LABEL_ROBOT)
        if pairs:
            raise ValueError(
                f"tool {str(self.tool)!r} in the {self.tool_hand} hand collides with the robot at reset "
                f"(tool geom, robot geom): {pairs}; move its geoms away from the body or give them "
                "contype=0 conaffinity=0"
            )

    # -- geometry --------------------------------------------------------------------------
    def _attach_self_point(self, site: str) -> None:
        """Fix the self point to the body surface the camera sees at the site's pixel.

        A user marks a point by clicking on the image, that is on the visible surface, and an
        image-based tracker follows that surface point, on the limb around the site: its body
        or the body next to it in the chain (at the wrist site the forearm shows, at the elbow
        the upper arm). The site itself lies inside the limb and moves differently in the
        image (by ~1 px a frame when the forearm turns about its axis). Where the ray to the
        site meets another body first (the site is hidden) or nothing, the site is used.
        """
        data, model = self.data, self.model
        site_id = model.site(site).id
        body = int(model.site_bodyid[site_id])
        point = data.site_xpos[site_id].copy()
        cam_pos = data.cam_xpos[self.physics.camera_id]
        geom = np.zeros(1, np.int32)
        head = int(model.cam_bodyid[self.physics.camera_id])
        x = mujoco.mj_ray(model, data, cam_pos, point - cam_pos, RENDERED_GROUPS, 1, head, geom)
        hit = int(model.geom_bodyid[geom[0]]) if x >= 0 else -1
        limb = (body, int(model.body_parentid[body]))  # the site's body and its parent
        if hit >= 0 and (hit in limb or int(model.body_parentid[hit]) == body):
            body, point = hit, cam_pos + x * (point - cam_pos)
        self._self_body = body
        self._self_local = data.xmat[body].reshape(3, 3).T @ (point - data.xpos[body])

    def self_point_world(self, data: mujoco.MjData | None = None) -> np.ndarray:
        """World position (3,) m of the tracked point (see ``_attach_self_point``)."""
        data = self.data if data is None else data
        b = self._self_body
        return data.xpos[b] + data.xmat[b].reshape(3, 3) @ self._self_local

    def self_point_pixel(self, data: mujoco.MjData | None = None) -> np.ndarray:
        """Pixel (u, v) of the tracked point (float64): the privileged p_self."""
        data = self.data if data is None else data
        uv, _ = self._gt.project_world(self.self_point_world(data), data)
        return uv

    def self_point_jacobian(self) -> np.ndarray:
        """Exact image Jacobian (2, Nj) px/rad of the tracked point (the oracle's J)."""
        cam_pos, mat = self._gt.camera_pose(self.data)
        point_cam = world_to_camera(self.self_point_world()[None], cam_pos, mat)
        return self._gt.jacobian(self.data, point_cam, np.array([self._self_body]), self._dof_idx)[0]

    def motion_jacobian(self, delta: float = 0.02, frames: int = 10) -> np.ndarray:
        """The image Jacobian (2, Nj) px/rad the tracked point actually follows.

        Where nothing but the active joints moves it (``simulate_targets`` False) this is
        ``self_point_jacobian``. Where passive joints move with them (a tool's swivel, a closed
        chain) it is measured: ``frames`` frames are simulated from a copy of the state with
        each active servo target moved by ``delta`` rad in turn, and J solves
        dp = J dq over those runs (dq the measured joint motion, dp the pixel motion, both
        relative to a run with the targets unchanged). Nothing of the env's state changes.
        """
        if not self.simulate_targets:
            return self.self_point_jacobian()
        runs = []
        for i in range(-1, len(self.active_joints)):
            ctrl = self.data.ctrl[self._act_idx].copy()
            if i >= 0:
                ctrl[i] += delta
            scratch = self._simulate(ctrl, frames)
            runs.append((scratch.qpos[self._qpos_idx].copy(), self.self_point_pixel(scratch)))
        (q0, p0), rest = runs[0], runs[1:]
        dq = np.stack([q - q0 for q, _ in rest], axis=1)  # (Nj, Nj): column i = run i
        dp = np.stack([p - p0 for _, p in rest], axis=1)  # (2, Nj)
        return dp @ np.linalg.pinv(dq)

    def _simulate(self, ctrl: np.ndarray, frames: int) -> mujoco.MjData:
        """The scratch data after ``frames`` frames simulated from the current state with the
        active servo targets set to ``ctrl`` (the env's own state is untouched)."""
        scratch = self._scratch
        mujoco.mj_copyData(scratch, self.model, self.data)
        scratch.ctrl[self._act_idx] = ctrl
        mujoco.mj_step(self.model, scratch, nstep=frames * N_SUBSTEPS)
        mujoco.mj_forward(self.model, scratch)
        return scratch

    def servo_targets(self) -> np.ndarray:
        """Position targets (Nj,) rad of the active joints' servos: the sum of the agent's own
        increments, which a robot knows (its commands), unlike the pixel positions."""
        return self.data.ctrl[self._act_idx].copy()

    def project_site(self, site: str, data: mujoco.MjData | None = None) -> np.ndarray:
        """Pixel (u, v) of a site in the head camera (float64)."""
        data = self.data if data is None else data
        uv, _ = self._gt.project_world(data.site(site).xpos, data)
        return uv

    def _in_margin(self, uv: np.ndarray) -> bool:
        mu, mv = self.target_margin * self.width, self.target_margin * self.height
        return bool(mu <= uv[0] <= self.width - 1 - mu and mv <= uv[1] <= self.height - 1 - mv)

    def _sample_target(self) -> np.ndarray:
        """Project the tracked point at a random joint configuration within
        ``target_joint_spread`` of the current one (so that it is reachable), or, where the arm
        has wandered so far that none of those projects inside the margin, of the task posture."""
        scratch = self._scratch
        posture = self._posture[[ROBOT_JOINTS.index(j) for j in self.active_joints]]
        for centre in (self.data.qpos[self._qpos_idx], posture):
            lo = np.maximum(self._range[:, 0], centre - self.target_joint_spread)
            hi = np.minimum(self._range[:, 1], centre + self.target_joint_spread)
            for _ in range(100):
                q = self.np_random.uniform(lo, hi)
                if self.simulate_targets:
                    self._simulate(q, TARGET_SETTLE_FRAMES)
                else:
                    scratch.qpos[:] = self.data.qpos
                    scratch.mocap_pos[:], scratch.mocap_quat[:] = self.data.mocap_pos, self.data.mocap_quat
                    scratch.qpos[self._qpos_idx] = q
                    mujoco.mj_kinematics(self.model, scratch)
                    mujoco.mj_camlight(self.model, scratch)
                uv = self.self_point_pixel(scratch)
                if self._in_margin(uv):
                    return uv.astype(np.float32)
        raise RuntimeError(
            f"no reachable target for site {self.self_site!r} inside a {self.target_margin:.0%} "
            "image margin in 200 draws: widen target_joint_spread or lower target_margin"
        )

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_open()
        target = self._target_option(options or {})  # before any state changes
        super().reset(seed=seed)
        physics = self.physics
        mujoco.mj_resetData(self.model, self.data)
        n = len(self.active_joints)
        self._set_posture(
            self.data, self.np_random.uniform(-self.reset_noise_scale, self.reset_noise_scale, n)
        )
        self.distractor.reset(self.np_random)
        self.distractor.apply(self.data, 0.0)
        physics.forward()
        if self.settle_frames:
            physics.step(self.settle_frames * N_SUBSTEPS)
            physics.forward()
        self._frame = 0
        self.self_site = self._initial_self_site
        self._redefined = False
        self._attach_self_point(self.self_site)
        self._prev_poses = FramePoses.capture(self.data)
        self._prev_qpos = self.data.qpos[self._qpos_idx].copy()
        self._joint_delta = np.zeros(len(self.active_joints))
        self._self_point = self.self_point_pixel().astype(np.float32)
        self._target = self._sample_target() if target is None else target
        self._success_count = 0
        self._depth_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._image = physics.render_rgb()
        return self._obs(), self._info(self._distance())

    def _target_option(self, options: dict) -> np.ndarray | None:
        unknown = set(options) - {"target"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; valid options: ['target']")
        if "target" not in options:
            return None
        target = np.asarray(options["target"], dtype=np.float32)
        if target.shape != (2,) or not self.observation_space["target"].contains(target):
            raise ValueError(
                f"options['target'] must be a pixel (u, v) inside the {self.width}x{self.height} "
                f"image, got {options['target']!r}"
            )
        return target

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this env is closed; make a new one")

    def _validate_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {a.shape}, expected {self.action_space.shape}: one value per "
                f"active joint {list(self.active_joints)}"
            )
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"action contains NaN or inf at indices {bad.tolist()}")
        return np.clip(a, -1.0, 1.0)

    def step(self, action):
        self._check_open()
        if self._image is None:
            raise RuntimeError("call reset() before step()")
        a = self._validate_action(action)
        ctrl = self.data.ctrl[self._act_idx] + a * self.max_dq
        if self.max_target_lead is not None:
            q = self.data.qpos[self._qpos_idx]
            ctrl = np.clip(ctrl, q - self.max_target_lead, q + self.max_target_lead)
        self.data.ctrl[self._act_idx] = np.clip(ctrl, self._range[:, 0], self._range[:, 1])
        self._prev_poses = FramePoses.capture(self.data)
        self._prev_qpos = self.data.qpos[self._qpos_idx].copy()
        self.physics.step(N_SUBSTEPS)
        self._frame += 1
        self.distractor.apply(self.data, self._frame * self.dt)
        self.physics.forward()
        self._joint_delta = self.data.qpos[self._qpos_idx] - self._prev_qpos

        retarget = self.retarget_every is not None and self._frame % self.retarget_every == 0
        if self._redefinition_due():
            self.self_site = self.redefine_self_site
            self._redefined = True
            self._attach_self_point(self.self_site)
            self._self_point = self.self_point_pixel().astype(np.float32)
            retarget = True  # the old target was the old point's
        if retarget:
            self._target = self._sample_target()
            self._success_count = 0
        self._image = self.physics.render_rgb()

        distance = self._distance()
        within = distance <= self.success_px
        self._success_count = self._success_count + 1 if within else 0
        info = self._info(distance)
        reward = info["reward_dist"] + info["reward_success"]
        return self._obs(), reward, False, False, info

    def _redefinition_due(self) -> bool:
        """From frame ``redefine_self_at`` on, once the new site is in view: a user cannot click
        on a point the camera does not show."""
        if self.redefine_self_at is None or self._redefined or self._frame < self.redefine_self_at:
            return False
        u, v = self.project_site(self.redefine_self_site)
        return bool(0 <= u <= self.width - 1 and 0 <= v <= self.height - 1)

    def _distance(self) -> float:
        return float(np.linalg.norm(self.self_point_pixel() - self._target))

    def _obs(self) -> dict[str, np.ndarray]:
        space = self.observation_space
        box = space["self_point"]
        return {
            "image": self._image.copy(),
            "joint_pos": np.clip(
                self.data.qpos[self._qpos_idx], space["joint_pos"].low, space["joint_pos"].high
            ).astype(np.float32),
            "joint_delta": np.clip(self._joint_delta, -MAX_JOINT_DELTA, MAX_JOINT_DELTA).astype(np.float32),
            "target": self._target.copy(),
            "self_point": np.clip(self._self_point, box.low, box.high),
        }

    def _info(self, distance: float) -> dict[str, Any]:
        within = distance <= self.success_px
        success = self._success_count >= self.success_frames
        p_self = self.self_point_pixel()
        return {
            "p_self": p_self.astype(np.float32),
            "p_target": self._target.copy(),
            "distance_px": distance,
            "within_success_px": bool(within),
            "success": bool(success),
            "is_success": bool(success),
            "self_site": self.self_site,
            "self_in_view": bool(0 <= p_self[0] <= self.width - 1 and 0 <= p_self[1] <= self.height - 1),
            "reward_dist": -self.distance_reward_weight * distance / math.hypot(self.width, self.height),
            "reward_success": self.success_reward_weight * float(within),
            "frame": self._frame,
        }

    def ground_truth(self) -> GroundTruth:
        """Exact depth, labels, dense Jacobian and flow of the current frame (computed now).

        Flow occlusion needs the previous frame's depth and segmentation too; they are
        rendered from the stored previous poses, or reused when ``ground_truth()`` ran on the
        previous frame (so calling it every frame costs one such render, not two).
        """
        self._check_open()
        if self._image is None:
            raise RuntimeError("call reset() before ground_truth()")
        physics = self.physics
        depth, body_id = self._frame_depth(self._frame, None)
        prev_depth, prev_body = self._frame_depth(self._frame - 1, self._prev_poses)
        return self._gt.compute(
            self.data,
            depth,
            body_id,
            physics.body_labels,
            self._dof_idx,
            self._prev_poses,
            prev_depth,
            prev_body,
        )

    def _frame_depth(self, frame: int, poses: FramePoses | None) -> tuple[np.ndarray, np.ndarray]:
        if frame < 0:  # before the first frame: the scene stood as it was at reset
            frame, poses = 0, None
        if frame not in self._depth_cache:
            self._depth_cache = {k: v for k, v in self._depth_cache.items() if k >= self._frame - 1}
            self._depth_cache[frame] = self.physics.render_depth_segmentation(poses)
        return self._depth_cache[frame]

    def render(self) -> np.ndarray | None:
        """The head-camera frame with the paper's markers: + at the true p_self, x at the target."""
        self._check_open()
        if self.render_mode is None or self._image is None:
            return None
        return draw_markers(self._image, self.self_point_pixel(), self._target)

    def close(self) -> None:
        if not self._closed:
            self.physics.close()
            self._closed = True
