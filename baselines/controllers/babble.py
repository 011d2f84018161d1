"""Motor babbling: seeded random joint targets, re-drawn every ``period`` frames.

The paper's robot learns its Jacobian while moving; babbling is that motion without a goal.
Targets are drawn within ``spread`` rad of the joint angles at reset, so the limb stays near
where it started, and in view (wider babbling swings the wrist out of the image).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dije_gym.seeding import policy_rng


class MotorBabbling:
    """Drive the active joints towards random targets (``reset()`` / ``act(obs)``).

    Args:
        env: the (possibly wrapped) task; its ``max_dq`` scales the actions.
        seed: seed of the policy's own generator (None: one from the env's seed, see
            ``dije_gym.seeding``; the env's randomness stays the env's).
        period: frames between target draws (15 = 0.5 s at 30 fps).
        spread: half-width (rad) of the uniform target box around the start angles.
        speed: the largest action, as a fraction of ``max_dq`` per frame.
    """

    def __init__(
        self, env: gym.Env, seed: int | None = None, period: int = 15, spread: float = 0.4, speed: float = 1.0
    ):
        if period < 1 or spread <= 0 or not 0 < speed <= 1:
            raise ValueError(
                "period must be >= 1 frame, spread > 0 rad and speed in (0, 1], "
                f"got {period}, {spread}, {speed}"
            )
        self.speed = float(speed)
        self.max_dq = float(env.unwrapped.max_dq)
        self.action_space = env.action_space
        self.env, self.period, self.spread, self._seed = env, period, spread, seed
        self.reset()

    def reset(self) -> None:
        self.rng = policy_rng(self.env, self._seed, type(self).__name__)
        self._center: np.ndarray | None = None
        self._frame = 0

    def recentre(self) -> None:
        """Head back to the start angles until the next draw (where a point nears the image
        border, say)."""
        if self._center is not None:
            self._target = self._center.copy()

    def act(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["joint_pos"], np.float64)
        if self._center is None:
            self._center = q.copy()
        if self._frame % self.period == 0:
            self._target = self._center + self.rng.uniform(-self.spread, self.spread, q.shape)
        self._frame += 1
        action = np.clip((self._target - q) / self.max_dq, -self.speed, self.speed)
        return action.astype(self.action_space.dtype)
