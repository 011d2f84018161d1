"""Kinematic motion of the distractor person (``assets/person.xml``).

The person moves on its own seeded schedule, independent of the robot: every parameter is
drawn from the env's ``np_random`` at reset and the pose is a pure function of time, so the
same seed replays the same motion bit for bit. Modes:

- ``none``: parked out of view.
- ``walk``: walks back and forth along a line across the view behind the robot's arm, turning
  at the ends, with a gait (legs, arm swing, bob) matched to its speed.
- ``chair``: seated on a swivel chair, swaying (lean, side bend), turning and gesturing, as in
  the paper's process figure.
- ``wave``: stands facing the robot and waves a hand close to the robot's arm.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

DISTRACTOR_MODES = ("none", "walk", "chair", "wave")
# The attributes ``reset`` draws: the distractor's whole state between resets.
_DRAWN = ("_params", "_wave_yaw", "_wave_offset")
PARKED = np.array([-50.0, 0.0, 0.0])
STANDING_PELVIS = 0.97
SEATED_PELVIS = 0.52


@dataclass(frozen=True)
class Stage:
    """Where a task wants the person (world xy, m): ``focus`` lies behind the robot's work
    area as seen from ``viewpoint``, and the walk line crosses the view there; in ``wave``
    mode the person stands so that its waving hand swings about ``wave_spot``."""

    viewpoint: tuple[float, float]
    focus: tuple[float, float]
    wave_spot: tuple[float, float]


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class Distractor:
    """Poses the person of a scene each frame. ``reset(np_random)`` then ``apply(data, t)``."""

    def __init__(self, model: mujoco.MjModel, mode: str, stage: Stage) -> None:
        if mode not in DISTRACTOR_MODES:
            raise ValueError(f"unknown distractor mode {mode!r}; valid modes: {', '.join(DISTRACTOR_MODES)}")
        self.mode = mode
        self.stage = stage
        self._person = model.body("person").mocapid[0]
        self._chair = model.body("person_chair").mocapid[0]
        names = [model.joint(j).name for j in range(model.njnt)]
        self._joints = {n: model.joint(n).qposadr[0] for n in names if n.startswith("person_")}
        self._dofs = np.array([model.joint(n).dofadr[0] for n in self._joints], dtype=np.intp)
        view = np.subtract(stage.focus, stage.viewpoint)
        self._forward = view / np.linalg.norm(view)  # from the robot towards the focus
        self._across = np.array([self._forward[1], -self._forward[0]])
        self._params: dict[str, float] = {}
        self._model = model

    def reset(self, np_random: np.random.Generator) -> None:
        u = np_random.uniform
        self._params = {
            # walk
            "depth": u(-0.25, 0.45),
            "half_length": u(0.8, 1.3),
            "offset": u(-0.3, 0.3),
            "speed": u(0.6, 1.1),
            "start": u(0.0, 1.0),
            "direction": float(np_random.choice([-1.0, 1.0])),
            # chair and wave
            "yaw": u(-0.5, 0.5),
            "f1": u(0.08, 0.25),
            "f2": u(0.15, 0.4),
            "f3": u(0.3, 0.7),
            "a1": u(0.4, 0.9),
            "phi1": u(0, 2 * np.pi),
            "phi2": u(0, 2 * np.pi),
            "phi3": u(0, 2 * np.pi),
            "wave_f": u(1.2, 2.2),
            "lateral": u(-0.15, 0.15),
        }
        if self.mode == "wave":
            self._wave_yaw = np.arctan2(-self._forward[1], -self._forward[0]) + 0.3 * self._params["yaw"]
            self._wave_offset = self._hand_offset(self._model, self._wave_yaw)

    def get_state(self) -> dict:
        """What ``reset`` drew (the person's motion), for a copy of the env to move alike."""
        return copy.deepcopy({k: v for k, v in vars(self).items() if k in _DRAWN})

    def set_state(self, state: dict) -> None:
        vars(self).update(copy.deepcopy(state))

    def apply(self, data: mujoco.MjData, t: float) -> None:
        """Set the person's pose at time ``t`` (s); the caller runs ``mj_forward`` afterwards."""
        angles: dict[str, float] = {}
        chair = PARKED
        if self.mode == "none":
            root, yaw, height = PARKED[:2], 0.0, STANDING_PELVIS
        elif self.mode == "walk":
            root, yaw, height, angles = self._walk(t)
        elif self.mode == "chair":
            root, yaw, height, angles = self._chair_pose(t)
            chair = np.array([root[0], root[1], 0.0])
        else:
            root, yaw, height, angles = self._wave(t)
        data.mocap_pos[self._person] = (root[0], root[1], height)
        data.mocap_quat[self._person] = _yaw_quat(yaw)
        data.mocap_pos[self._chair] = chair
        data.mocap_quat[self._chair] = _yaw_quat(yaw)
        for name, adr in self._joints.items():
            data.qpos[adr] = angles.get(name, 0.0)
        data.qvel[self._dofs] = 0.0

    # -- modes -----------------------------------------------------------------------------
    def _walk(self, t: float):
        p = self._params
        center = np.asarray(self.stage.focus) + p["depth"] * self._forward + p["offset"] * self._across
        length = 2 * p["half_length"]
        leg_time, turn_time = length / p["speed"], 0.9
        period = 2 * (leg_time + turn_time)
        s = (t + p["start"] * period) % period
        line = p["direction"] * self._across
        # Four phases: walk out, turn on the spot, walk back, turn; the yaw turns by pi in each turn.
        if s < leg_time:
            x, walking, turned = s / leg_time, 1.0, 0.0
        elif s < leg_time + turn_time:
            x, walking, turned = 1.0, 0.0, (s - leg_time) / turn_time
        elif s < 2 * leg_time + turn_time:
            x, walking, turned = 1.0 - (s - leg_time - turn_time) / leg_time, 1.0, 1.0
        else:
            x, walking, turned = 0.0, 0.0, 1.0 + (s - 2 * leg_time - turn_time) / turn_time
        root = center + (x - 0.5) * length * line
        yaw = np.arctan2(line[1], line[0]) + np.pi * turned
        # Gait: one stride (two steps) covers about 1.4 m.
        phase = 2 * np.pi * t * p["speed"] / 1.4
        swing = walking * 0.45 + (1 - walking) * 0.1
        angles = {
            "person_l_hip": swing * np.sin(phase),
            "person_r_hip": -swing * np.sin(phase),
            "person_l_knee": 0.6 * swing * (1 + np.sin(phase - np.pi / 2)),
            "person_r_knee": 0.6 * swing * (1 + np.sin(phase + np.pi / 2)),
            "person_l_shoulder_p": -0.7 * swing * np.sin(phase),
            "person_r_shoulder_p": 0.7 * swing * np.sin(phase),
            "person_l_shoulder_r": 0.1,
            "person_r_shoulder_r": 0.1,
            "person_l_elbow": 0.3 + 0.2 * swing,
            "person_r_elbow": 0.3 + 0.2 * swing,
            "person_waist_y": 0.1 * swing * np.sin(phase),
        }
        height = STANDING_PELVIS - 0.03 * swing * (1 - np.cos(2 * phase)) / 2
        return root, yaw, height, angles

    def _chair_pose(self, t: float):
        p = self._params
        root = np.asarray(self.stage.focus) + (0.1 + p["depth"] * 0.5) * self._forward
        root = root + p["lateral"] * 2 * self._across
        facing = np.arctan2(-self._forward[1], -self._forward[0]) + p["yaw"]
        w = 2 * np.pi * t
        yaw = facing + p["a1"] * np.sin(p["f1"] * w + p["phi1"])
        angles = {
            "person_l_hip": 1.5,
            "person_r_hip": 1.5,
            "person_l_knee": 1.5,
            "person_r_knee": 1.5,
            "person_waist_p": 0.15 + 0.2 * np.sin(p["f2"] * w + p["phi2"]),
            "person_waist_r": 0.15 * np.sin(p["f3"] * w + p["phi3"]),
            "person_waist_y": 0.3 * np.sin(p["f2"] * w + p["phi3"]),
            "person_neck_y": 0.5 * np.sin(p["f3"] * w + p["phi1"]),
            "person_l_shoulder_p": 0.6 + 0.5 * np.sin(p["f3"] * w + p["phi2"]),
            "person_r_shoulder_p": 0.4 + 0.4 * np.sin(p["f2"] * w + p["phi1"]),
            "person_l_shoulder_r": 0.2,
            "person_r_shoulder_r": 0.2,
            "person_l_elbow": 1.0 + 0.4 * np.sin(p["f2"] * w),
            "person_r_elbow": 1.2 + 0.3 * np.sin(p["f3"] * w),
        }
        return root, yaw, SEATED_PELVIS, angles

    def _wave_angles(self, t: float) -> dict[str, float]:
        p = self._params
        w = 2 * np.pi * t
        wave = np.sin(p["wave_f"] * w)
        return {
            "person_r_shoulder_p": 1.1 + 0.15 * np.sin(p["f2"] * w + p["phi1"]),
            "person_r_shoulder_r": 0.35 + 0.35 * wave,
            "person_r_elbow": 0.9 + 0.4 * wave,
            "person_l_shoulder_p": 0.1,
            "person_l_elbow": 0.3,
            "person_waist_y": 0.15 * np.sin(p["f1"] * w + p["phi2"]),
            "person_neck_y": 0.3 * np.sin(p["f1"] * w + p["phi3"]),
        }

    def _hand_offset(self, model: mujoco.MjModel, yaw: float) -> np.ndarray:
        """xy of the waving hand relative to the root, mid-wave, found by forward kinematics."""
        scratch = mujoco.MjData(model)
        scratch.mocap_pos[self._person] = (0.0, 0.0, STANDING_PELVIS)
        scratch.mocap_quat[self._person] = _yaw_quat(yaw)
        for name, angle in self._wave_angles(0.0).items():
            scratch.qpos[self._joints[name]] = angle
        mujoco.mj_kinematics(model, scratch)
        return scratch.geom("person_r_hand").xpos[:2].copy()

    def _wave(self, t: float):
        p = self._params
        # Face the robot and stand where the right hand swings about the stage's wave spot,
        # just behind the robot's hand as the camera sees it.
        root = np.asarray(self.stage.wave_spot) - self._wave_offset + p["lateral"] * self._across
        return root, self._wave_yaw, STANDING_PELVIS, self._wave_angles(t)
