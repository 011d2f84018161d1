"""Image-Jacobian visual servoing: the paper's control law (section IV-B) and its peers.

Every controller here drives the tracked point p_self onto the target pixel with

    dq = k_p J^# (p_target - p_self),   J^# = J^T (J J^T + (lambda sigma_max(J))^2 I)^-1

(a damped pseudo-inverse, damping relative to J's largest singular value so that it does not
depend on J's scale), planned every ``period`` frames and spread evenly over them as joint
increments. They differ only in where J and p_self come from:

- ``DIJEServo``: J_self and p_self_est of ``DIJEWrapper`` (the dense estimate, markerless);
- ``OracleServo``: the exact J and p_self of the simulation (the upper bound);
- ``BroydenServo`` / ``SparseKalmanServo`` (``dije_gym.baselines.controllers.sparse``): one J learnt
  at the tracked point only.

A learning controller starts knowing nothing: J = 0 gives dq = 0. It first explores, with
gentle motor babbling (small and slow, so that the point stays in view and the tracker can
follow it), until its J at the point is informative: the largest variance of its J columns
below ``explore_var`` (after at least ``explore_min`` and at most ``explore_max`` frames).
When the user redefines p_self (``obs["self_point"]`` changes), the dense estimate already
holds J there; a sparse one must start again.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dije_gym.baselines.controllers.babble import MotorBabbling
from dije_gym.validation import check_count, check_number

# The servo adapts to what it measures instead of constants per tool:
# - the lag: a position servo follows its target |lead| / |dq| frames late (lead = joint_target
#   - joint_pos, dq the measured motion); an integrating command loop with gain g and lag d
#   oscillates once g d is large, so the gain is held to g d <= LAG_MARGIN;
# - the speed: the image motion stays below MAX_IMAGE_SPEED of the image width per frame,
#   where flow and tracker keep hold of the point. The command's motion is predicted with J
#   and corrected by how fast the point was seen to move for the motion commanded (a J
#   estimated low makes the point move faster than J predicts).
LAG_MARGIN = 0.6
MAX_IMAGE_SPEED = 0.02  # of the image width per frame
LAG_SMOOTHING = 0.1  # weight of a new lag measurement in the running estimate
MOVING_DQ = 1e-3  # rad/frame: slower motion gives no lag measurement
MAX_LAG = 30.0  # frames


def damped_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """J^T (J J^T + (damping sigma_max)^2 I)^-1 for a 2 x Nj J; zero for J = 0."""
    J = np.asarray(J, np.float64)
    sigma = np.linalg.norm(J, 2)
    if not np.isfinite(sigma) or sigma < 1e-9:
        return np.zeros(J.T.shape)
    return J.T @ np.linalg.inv(J @ J.T + (damping * sigma) ** 2 * np.eye(J.shape[0]))


class ImageJacobianServo:
    """Base of the servo controllers (``reset()`` / ``act(obs)``).

    Args:
        env: the task (wrapped in ``DIJEWrapper`` where the controller reads its keys).
        gain: k_p, the fraction of the pixel error one command corrects.
        period: frames between commands (the paper: 21, one every 0.7 s at 30 fps).
        damping: lambda of the damped pseudo-inverse, relative to sigma_max(J).
        explore_var: J is informative once its largest column variance is below this,
            (px/rad)^2.
        explore_min, explore_max: bounds of the exploration, frames.
        explore_spread, explore_speed: babbling box half-width (rad) and speed (of max_dq).
        max_speed: the largest servo action, as a fraction of max_dq per frame.
        seed: seed of the exploration's generator (None: one from the env's seed, so that the
            env seed alone reproduces an episode).
    """

    learns = True
    # Observation keys the controller reads beyond the task's own (``DIJEWrapper``'s).
    required_keys: tuple[str, ...] = ()

    def __init__(
        self,
        env: gym.Env,
        gain: float = 0.3,
        period: int = 1,
        damping: float = 0.05,
        explore_var: float = 2000.0,
        explore_min: int = 30,
        explore_max: int = 150,
        explore_spread: float = 0.15,
        explore_speed: float = 0.3,
        max_speed: float = 1.0,
        seed: int | None = None,
    ) -> None:
        self.gain = check_number("gain", gain, "fraction of the error per command")
        self.period = check_count("period", period, "frames")
        self.damping = check_number("damping", damping, "relative to sigma_max", allow_low=True)
        self.explore_var = check_number("explore_var", explore_var, "(px/rad)^2")
        self.explore_min = int(explore_min)
        self.explore_max = check_count("explore_max", explore_max, "frames")
        self.max_speed = check_number("max_speed", max_speed, "fraction of max_dq")
        if self.max_speed > 1:
            raise ValueError(f"max_speed must be in (0, 1], got {max_speed!r}")
        if not 0 <= self.explore_min <= self.explore_max:
            raise ValueError(f"explore_min must be in 0..explore_max ({explore_max}), got {explore_min!r}")
        missing = [k for k in self.required_keys if k not in env.observation_space.spaces]
        if missing:
            raise ValueError(
                f"{type(self).__name__} needs the observation keys {missing}: wrap the env in "
                "dije_gym.DIJEWrapper"
            )
        self.env = env
        self.max_image_speed = MAX_IMAGE_SPEED * env.observation_space["image"].shape[1]
        self.max_dq = float(env.unwrapped.max_dq)
        self.action_space = env.action_space
        self.n_joints = int(env.action_space.shape[0])
        self._babble = MotorBabbling(env, seed=seed, spread=explore_spread, speed=explore_speed)
        self.reset()

    def reset(self) -> None:
        self._babble.reset()
        self._self_point: np.ndarray | None = None
        self._rate = np.zeros(self.n_joints)
        self._frame = 0
        self.lag = 1.0  # frames: the running estimate of the servos' lag
        self.speed_ratio = 1.0  # measured / predicted image speed of the point, running
        self._last_point: np.ndarray | None = None
        self._predicted_speed = 0.0
        self._start_exploring()

    def _start_exploring(self) -> None:
        self.exploring = self.learns
        self.explored_frames = 0
        self._babble.reset()

    # -- what subclasses provide -----------------------------------------------------------
    def point(self, obs: dict) -> np.ndarray:
        """p_self the controller servos, px."""
        raise NotImplementedError

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        """J (2, Nj) px/rad at p_self and its column variances (Nj,) or None."""
        raise NotImplementedError

    def observe(self, obs: dict, redefined: bool) -> None:
        """Learn from the frame (sparse estimators update their J here)."""

    # -- the loop --------------------------------------------------------------------------
    def _measure(self, obs: dict, J: np.ndarray) -> None:
        """Update the lag and speed-ratio estimates from the frame just seen."""
        dq = np.asarray(obs["joint_delta"], np.float64)
        point = self.point(obs)
        if np.linalg.norm(dq) > MOVING_DQ:
            lead = np.linalg.norm(np.asarray(obs["joint_target"], np.float64) - obs["joint_pos"])
            self.lag += LAG_SMOOTHING * (min(lead / np.linalg.norm(dq), MAX_LAG) - self.lag)
            predicted = float(np.linalg.norm(J @ dq))
            if self._last_point is not None and predicted > 0.5:  # px: enough motion to compare
                seen = float(np.linalg.norm(point - self._last_point))
                ratio = np.clip(seen / predicted, 0.5, 4.0)
                self.speed_ratio += LAG_SMOOTHING * (ratio - self.speed_ratio)
        self._last_point = point

    def act(self, obs: dict) -> np.ndarray:
        self_point = np.asarray(obs["self_point"])
        redefined = self._self_point is not None and not np.array_equal(self_point, self._self_point)
        self._self_point = self_point.copy()
        self.observe(obs, redefined)
        J, variance = self.jacobian(obs)
        self._measure(obs, J)
        if self.exploring:
            informative = variance is None or float(np.max(variance)) < self.explore_var
            done = self.explored_frames >= self.explore_min and informative
            if done or self.explored_frames >= self.explore_max:
                self.exploring = False
                self._frame = 0
            else:
                self.explored_frames += 1
                return self._babble.act(obs)
        if self._frame % self.period == 0:
            error = np.asarray(obs["target"], np.float64) - self.point(obs)
            gain = min(self.gain, LAG_MARGIN / max(self.lag, 1e-9))
            self._rate = gain * damped_pinv(J, self.damping) @ error / self.period
            image_speed = float(np.linalg.norm(J @ self._rate)) * self.speed_ratio
            if image_speed > self.max_image_speed:
                self._rate *= self.max_image_speed / image_speed
        self._frame += 1
        limit = self.max_speed
        return np.clip(self._rate / self.max_dq, -limit, limit).astype(self.action_space.dtype)


class DIJEServo(ImageJacobianServo):
    """The paper's markerless servo: J_self and p_self_est from ``DIJEWrapper``."""

    required_keys = ("J_self", "J_self_var", "p_self_est")

    def point(self, obs: dict) -> np.ndarray:
        return np.asarray(obs["p_self_est"], np.float64)

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        return np.asarray(obs["J_self"], np.float64), np.asarray(obs["J_self_var"], np.float64)


class OracleServo(ImageJacobianServo):
    """The upper bound: the simulation's exact J and p_self (privileged; no exploration)."""

    learns = False

    def point(self, obs: dict) -> np.ndarray:
        return self.env.unwrapped.self_point_pixel()

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        return self.env.unwrapped.motion_jacobian(), None
