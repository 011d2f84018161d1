"""``ServoEnv``: the Gymnasium side shared by the DIJE tasks.

A servo task moves a point of the robot's body (or of a tool it holds), seen by the head
camera, onto a target pixel, with joint-angle increments of a few active joints. A task is a
``TaskConfig`` (``task_config.py``: joints, sites, tool, limits), plus, where it needs one, a
model edit (``_edit_spec``) or a target rule (``_sample_target``). The parts live beside this
file: the simulation (``physics.py``), the tracked point (``self_point.py``), targets
(``targets.py``), ground truth (``ground_truth.py``, ``gt_cache.py``), the person
(``distractor.py``).
"""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from dije_gym.envs.distractor import Distractor
from dije_gym.envs.ground_truth import GroundTruth, GroundTruthCamera
from dije_gym.envs.gt_cache import DepthCache
from dije_gym.envs.physics import ROBOT_JOINTS, FramePoses, HumanoidPhysics
from dije_gym.envs.posture import fit_posture
from dije_gym.envs.self_point import SelfPoint
from dije_gym.envs.targets import DRAWS, NoTargetError, in_margin, joint_space_target
from dije_gym.envs.task_config import RENDER_MODES, TaskConfig
from dije_gym.envs.tools import describe_direction, robot_contacts, tool_path
from dije_gym.labels import LABEL_ROBOT, LABEL_TOOL
from dije_gym.seeding import generator_state, restore_generator
from dije_gym.validation import check_count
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
# Frames simulated from a random servo target to find where a closed chain takes the point.
TARGET_SETTLE_FRAMES = 30
# The simulation's full integration state: what a copy must carry to step bit-identically.
SIM_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
# The env's own per-episode state (besides the simulation and the person), for copies.
EPISODE_STATE = (
    "_frame",
    "_target",
    "_success_count",
    "self_site",
    "_redefined",
    "_self",
    "_prev_poses",
    "_prev_qpos",
    "_joint_delta",
    "_self_point",
    "_image",
    "_np_random_seed",
)


class ServoEnv(gym.Env, EzPickle):
    """Base of the DIJE servo tasks; see ``ReachEnv`` for the documented interface.

    ``env.config`` is the task's ``TaskConfig`` with the ``gym.make`` keyword arguments
    applied. ``copy.deepcopy(env)`` and pickling carry the whole state (simulation, person,
    ``np_random``), so that a copy steps bit-identically to the original.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": FPS}
    default_config: ClassVar[TaskConfig]
    reset_options: ClassVar[tuple[str, ...]] = ("target",)  # reset(options=...)'s keys

    def __init__(self, **kwargs: Any) -> None:
        EzPickle.__init__(self, **kwargs)
        self.config = config = self.default_config.configure(**kwargs)
        self.width, self.height = config.width, config.height
        self.render_mode = config.render_mode
        self.active_joints = config.active_joints
        self.max_dq = config.max_dq
        self.success_px = config.success_threshold_px
        self.tool, self.tool_hand = config.tool, config.tool_hand
        self.retarget_every, self.redefine_self_at = config.retarget_every, config.redefine_self_at
        self.redefine_self_site = config.redefine_self_site
        self.physics = HumanoidPhysics(
            config.scene_file,
            self.width,
            self.height,
            config.shadows,
            config.multisample,
            tool=None if self.tool is None else str(tool_path(self.tool)),
            tool_hand=self.tool_hand,
            edit=self._edit_spec,
            keyframe=config.keyframe,
            tool_texture=config.tool_texture,
        )
        try:
            self._bind()
            self._check_tool_clear()
            self._fit_posture()
        except Exception:
            self.physics.close()  # free the GL context of an env that will never exist
            raise

        self.dt = self.model.opt.timestep * N_SUBSTEPS
        if abs(self.dt - 1.0 / FPS) > 1e-9:
            raise ValueError(f"the scene's timestep gives {1 / self.dt:.3g} frames/s; the tasks run at {FPS}")
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        nj = len(self.active_joints)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(nj,), dtype=np.float32)
        pixel_high = np.array([self.width - 1, self.height - 1], np.float32)
        joint_low = (self._range[:, 0] - JOINT_MARGIN).astype(np.float32)
        joint_high = (self._range[:, 1] + JOINT_MARGIN).astype(np.float32)
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (self.height, self.width, 3), np.uint8),
                "joint_pos": spaces.Box(joint_low, joint_high, dtype=np.float32),
                "joint_delta": spaces.Box(-MAX_JOINT_DELTA, MAX_JOINT_DELTA, (nj,), np.float32),
                "joint_target": spaces.Box(
                    self._range[:, 0].astype(np.float32),
                    self._range[:, 1].astype(np.float32),
                    dtype=np.float32,
                ),
                "target": spaces.Box(np.zeros(2, np.float32), pixel_high, dtype=np.float32),
                "self_point": spaces.Box(np.zeros(2, np.float32), pixel_high, dtype=np.float32),
            }
        )
        self._image: np.ndarray | None = None
        self._frame = 0
        self._closed = False

    def _bind(self) -> None:
        """Look up the task's names in the loaded model (raises ValueError for unknown sites)."""
        config, physics = self.config, self.physics
        self.model, self.data = physics.model, physics.data
        self.camera_name = physics.camera_name
        sites = physics.site_names()
        self.self_site = self._initial_self_site = config.self_site
        for name in (config.self_site, config.redefine_self_site):
            if name not in sites:
                raise ValueError(f"unknown site {name!r}; valid sites: {sites}")
        joints = self.active_joints
        self._qpos_idx = physics.qpos_index(joints)
        self._dof_idx = physics.dof_index(joints)
        self._act_idx = physics.actuator_index(joints)
        self._range = physics.joint_range(joints)
        self._all_qpos = physics.qpos_index(ROBOT_JOINTS)
        self._all_act = physics.actuator_index(ROBOT_JOINTS)
        self._posture = np.array([physics.posture[j] for j in ROBOT_JOINTS])
        held = [j for j in ROBOT_JOINTS if j not in joints]
        self.model.dof_armature[physics.dof_index(held)] = HELD_ARMATURE
        self.distractor = Distractor(self.model, config.distractor, config.stage)
        self._gt = GroundTruthCamera(self.model, physics.camera_id, self.width, self.height)
        self._depth = DepthCache(physics.render_depth_segmentation)
        self._scratch = mujoco.MjData(self.model)

    def _edit_spec(self, spec: mujoco.MjSpec, posture: dict[str, float]) -> None:
        """A task's additions to the model before it is compiled (``posture``: the keyframe's
        joint angles by name).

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
                lock.data[:5] = [posture[joint], 0.0, 0.0, 0.0, 0.0]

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
        contacts = robot_contacts(self.model, data, labels == LABEL_TOOL, labels == LABEL_ROBOT)
        if contacts:
            first = {}  # a pair of geoms may touch at several points: the first one's direction
            for mine, other, way in contacts:
                first.setdefault((mine, other), way)
            where = "; ".join(
                f"tool geom {mine!r} touches robot geom {other!r}: move it along {describe_direction(way)}"
                for (mine, other), way in first.items()
            )
            raise ValueError(
                f"tool {str(self.tool)!r} in the {self.tool_hand} hand collides with the robot in the "
                f"task posture: {where} (directions in the tool file's frame, whose grip site lands "
                "on the hand's attachment frame, z out of the fist); or give those geoms contype=0 "
                "conaffinity=0"
            )

    def _fit_posture(self) -> None:
        """At reset the tracked point must be in view, inside the target margin. Where the
        keyframe does not show it (a user's tool pointing out of the image), the active joints
        take the nearest posture in their range that does, with the tool clear of the body."""
        active = [ROBOT_JOINTS.index(j) for j in self.active_joints]
        site = self.config.self_site

        def pose(q: np.ndarray) -> mujoco.MjData:
            data = self._scratch
            mujoco.mj_resetData(self.model, data)
            posture = self._posture.copy()
            posture[active] = q
            data.qpos[self._all_qpos], data.ctrl[self._all_act] = posture, posture
            return data

        def shows(q: np.ndarray) -> bool:
            data = pose(q)
            mujoco.mj_kinematics(self.model, data)
            mujoco.mj_camlight(self.model, data)
            return self._in_margin(self.project_site(site, data))

        def accept(q: np.ndarray) -> bool:
            data = pose(q)
            if self.config.reset_settle_frames:  # the tool's load, passive joints: where it rests
                mujoco.mj_step(self.model, data, nstep=self.config.reset_settle_frames * N_SUBSTEPS)
            mujoco.mj_forward(self.model, data)
            labels = self.physics.body_labels
            clear = not robot_contacts(self.model, data, labels == LABEL_TOOL, labels == LABEL_ROBOT)
            return clear and self._in_margin(self.project_site(site, data))

        q = fit_posture(self._posture[active], self._range, shows, accept)
        if q is None:
            held = self.tool is not None
            side = self.tool_hand[0] + "_"
            if held and not any(j.startswith(side) for j in self.active_joints):
                arm = [j for j in ROBOT_JOINTS if j.startswith(side) and "wrist" not in j][:4]
                raise ValueError(
                    f"the tool in the {self.tool_hand} hand cannot be brought into view: none of the "
                    f"active joints {list(self.active_joints)} moves that arm; give its joints, e.g. "
                    f"active_joints={arm}"
                )
            raise ValueError(
                f"the tracked point {site!r} is not in view inside a {self.config.target_margin:.0%} "
                f"image margin in the task posture, nor in any posture of the active joints "
                f"{list(self.active_joints)} within their range"
                + (
                    " that keeps the tool clear of the body: point the tool out of the fist (+z of "
                    "the hand's attachment frame), choose other"
                    if held
                    else ": choose other"
                )
                + " active_joints or self_site, or lower target_margin"
            )
        self._posture[active] = q

    # -- read-only views of the episode ---------------------------------------------------
    @property
    def frame(self) -> int:
        """Frames stepped since the last reset (also ``info["frame"]``)."""
        return self._frame

    @property
    def target(self) -> np.ndarray:
        """The current target pixel (u, v) (a copy; also ``obs["target"]``)."""
        return self._target.copy()

    @property
    def joint_range(self) -> np.ndarray:
        """(Nj, 2) rad: the active joints' limits, in action order."""
        return self._range.copy()

    @property
    def previous_poses(self) -> FramePoses:
        """The kinematics of the previous frame, which the ground-truth flow starts from."""
        return self._prev_poses

    @property
    def camera(self) -> GroundTruthCamera:
        """The head camera's projection and exact Jacobians (``ground_truth.GroundTruthCamera``)."""
        return self._gt

    # -- the tracked point -----------------------------------------------------------------
    def self_point_world(self, data: mujoco.MjData | None = None) -> np.ndarray:
        """World position (3,) m of the tracked point (``self_point.SelfPoint``)."""
        return self._self.world(self.data if data is None else data)

    def self_point_pixel(self, data: mujoco.MjData | None = None) -> np.ndarray:
        """Pixel (u, v) of the tracked point (float64): the privileged p_self."""
        return self._self.pixel(self._gt, self.data if data is None else data)

    def self_point_jacobian(self) -> np.ndarray:
        """Exact image Jacobian (2, Nj) px/rad of the tracked point (the oracle's J)."""
        return self._self.jacobian(self._gt, self.data, self._dof_idx)

    def motion_jacobian(self, delta: float = 0.02, frames: int = 10) -> np.ndarray:
        """The image Jacobian (2, Nj) px/rad the tracked point actually follows.

        Where nothing but the active joints moves it (``simulate_targets`` False) this is
        ``self_point_jacobian``. Where passive joints move with them (a tool's swivel, a closed
        chain) it is measured: ``frames`` frames are simulated from a copy of the state with
        each active servo target moved by ``delta`` rad in turn, and J solves
        dp = J dq over those runs (dq the measured joint motion, dp the pixel motion, both
        relative to a run with the targets unchanged). Nothing of the env's state changes.
        """
        real = isinstance(delta, (int, float, np.integer, np.floating)) and not isinstance(delta, bool)
        if not (real and math.isfinite(delta) and delta != 0):
            raise ValueError(f"delta must be a finite, nonzero number (rad), got {delta!r}")
        frames = check_count("frames", frames, "frames")
        if not self.config.simulate_targets:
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

    def _posed(self, q: np.ndarray) -> mujoco.MjData:
        """The scratch data with the active joints at ``q`` and everything else as now."""
        scratch = self._scratch
        scratch.qpos[:] = self.data.qpos
        scratch.mocap_pos[:], scratch.mocap_quat[:] = self.data.mocap_pos, self.data.mocap_quat
        scratch.qpos[self._qpos_idx] = q
        mujoco.mj_kinematics(self.model, scratch)
        mujoco.mj_camlight(self.model, scratch)
        return scratch

    def servo_targets(self) -> np.ndarray:
        """Position targets (Nj,) rad of the active joints' servos: the sum of the agent's own
        increments, which a robot knows (its commands); also ``obs["joint_target"]``."""
        return self.data.ctrl[self._act_idx].copy()

    def project_site(self, site: str, data: mujoco.MjData | None = None) -> np.ndarray:
        """Pixel (u, v) of a site in the head camera (float64)."""
        data = self.data if data is None else data
        uv, _ = self._gt.project_world(data.site(site).xpos, data)
        return uv

    # -- targets ---------------------------------------------------------------------------
    def _in_margin(self, uv: np.ndarray) -> bool:
        return in_margin(uv, self.width, self.height, self.config.target_margin)

    def _acceptable_target(self, uv: np.ndarray) -> bool:
        """Inside the margin and at least ``min_target_distance`` (of the image width) from
        where the tracked point is now."""
        far = (
            float(np.linalg.norm(uv - self.self_point_pixel()))
            >= self.config.min_target_distance * self.width
        )
        return far and self._in_margin(uv)

    def _sample_target(self) -> np.ndarray:
        """Project the tracked point at a random joint configuration within
        ``target_joint_spread`` of the current one (so that it is reachable), or, where the arm
        has wandered so far that none of those projects inside the margin, of the task posture,
        or anywhere in the joints' range (``joint_space_target``)."""
        config = self.config
        if config.simulate_targets:

            def project(q: np.ndarray) -> np.ndarray:
                return self.self_point_pixel(self._simulate(q, TARGET_SETTLE_FRAMES))
        else:

            def project(q: np.ndarray) -> np.ndarray:
                return self.self_point_pixel(self._posed(q))

        posture = self._posture[[ROBOT_JOINTS.index(j) for j in self.active_joints]]
        centres = (self.data.qpos[self._qpos_idx].copy(), posture)
        uv = joint_space_target(
            self.np_random, centres, self._range, config.target_joint_spread, project, self._acceptable_target
        )
        if uv is None:
            raise NoTargetError(
                f"no reachable target for site {self.self_site!r} inside a {config.target_margin:.0%} "
                f"image margin in {3 * DRAWS} draws (around the current angles, the task posture and "
                "anywhere in the joints' range): lower target_margin or min_target_distance"
            )
        return uv

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_open()
        target = self._target_option(options or {})  # before any state changes
        super().reset(seed=seed)
        physics, config = self.physics, self.config
        mujoco.mj_resetData(self.model, self.data)
        n = len(self.active_joints)
        noise = config.reset_noise_scale
        self._set_posture(self.data, self.np_random.uniform(-noise, noise, n))
        self.distractor.reset(self.np_random)
        self.distractor.apply(self.data, 0.0)
        physics.forward()
        if config.reset_settle_frames:
            physics.step(config.reset_settle_frames * N_SUBSTEPS)
            physics.forward()
        self._frame = 0
        self.self_site = self._initial_self_site
        self._redefined = False
        self._self = SelfPoint.at_site(self.model, self.data, self.self_site, physics.camera_id)
        self._prev_poses = FramePoses.capture(self.data)
        self._prev_qpos = self.data.qpos[self._qpos_idx].copy()
        self._joint_delta = np.zeros(n)
        self._self_point = self.self_point_pixel().astype(np.float32)
        self._target = self._sample_target() if target is None else target
        self._success_count = 0
        self._depth.clear()
        self._image = physics.render_rgb()
        return self._obs(), self._info(self._distance())

    def _target_option(self, options: dict) -> np.ndarray | None:
        unknown = set(options) - set(self.reset_options)
        if unknown:
            raise ValueError(
                f"unknown reset options {sorted(unknown)}; valid options: {list(self.reset_options)}"
            )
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
        lead = self.config.max_target_lead
        if lead is not None:
            q = self.data.qpos[self._qpos_idx]
            ctrl = np.clip(ctrl, q - lead, q + lead)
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
            self._self = SelfPoint.at_site(self.model, self.data, self.self_site, self.physics.camera_id)
            self._self_point = self.self_point_pixel().astype(np.float32)
            retarget = True  # the old target was the old point's
        if retarget:
            try:
                self._target = self._sample_target()
            except NoTargetError as err:
                # The step has happened: raising now would leave it half done, and a long run
                # would die at a random frame. The point keeps its target until the next draw.
                warnings.warn(f"{err}; the current target is kept", RuntimeWarning, stacklevel=2)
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
            "joint_target": self.servo_targets().astype(np.float32),
            "target": self._target.copy(),
            "self_point": np.clip(self._self_point, box.low, box.high),
        }

    def _info(self, distance: float) -> dict[str, Any]:
        within = distance <= self.success_px
        config = self.config
        p_self = self.self_point_pixel()
        return {
            "p_self": p_self.astype(np.float32),
            "p_target": self._target.copy(),
            "distance_px": distance,
            "within_success_px": bool(within),
            "success": bool(self._success_count >= config.success_frames),
            "self_site": self.self_site,
            "self_in_view": bool(0 <= p_self[0] <= self.width - 1 and 0 <= p_self[1] <= self.height - 1),
            "reward_dist": -config.distance_reward_weight * distance / math.hypot(self.width, self.height),
            "reward_success": config.success_reward_weight * float(within),
            "frame": self._frame,
        }

    def ground_truth(self) -> GroundTruth:
        """Exact depth, labels, dense Jacobian and flow of the current frame (computed now)."""
        self._check_open()
        if self._image is None:
            raise RuntimeError("call reset() before ground_truth()")
        depth, body_id = self._depth.get(self._frame, self._frame, None)
        prev_depth, prev_body = self._depth.get(self._frame - 1, self._frame, self._prev_poses)
        return self._gt.compute(
            self.data,
            depth,
            body_id,
            self.physics.body_labels,
            self._dof_idx,
            self._prev_poses,
            prev_depth,
            prev_body,
        )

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

    # -- copies ----------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """The whole episode state: the simulation's integration state, the person's drawn
        motion, ``np_random`` and the env's own counters (None before the first reset)."""
        if self._image is None:
            return {}
        sim = np.empty(mujoco.mj_stateSize(self.model, SIM_STATE))
        mujoco.mj_getState(self.model, self.data, sim, SIM_STATE)
        own = {name: getattr(self, name) for name in self._episode_state()}
        return {
            "sim": sim,
            "distractor": self.distractor.get_state(),
            "np_random": generator_state(self.np_random),
            "own": copy.deepcopy(own),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore ``get_state()``'s result (of an env made with the same arguments)."""
        if not state:
            return
        mujoco.mj_setState(self.model, self.data, state["sim"], SIM_STATE)
        self.physics.forward()
        self.distractor.set_state(state["distractor"])
        # Its SeedSequence too: the wrapper spawns the clustering's seed from it.
        self.np_random = restore_generator(self.np_random, state["np_random"])
        for name, value in copy.deepcopy(state["own"]).items():
            setattr(self, name, value)
        self._depth.clear()

    def _episode_state(self) -> tuple[str, ...]:
        return EPISODE_STATE

    def __getstate__(self) -> dict[str, Any]:
        return {**EzPickle.__getstate__(self), "episode": self.get_state()}

    def __setstate__(self, d: dict[str, Any]) -> None:
        EzPickle.__setstate__(self, d)
        self.set_state(d.get("episode", {}))
