"""Uniform random joint-increment actions: the floor every controller must beat."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dije_gym.seeding import policy_rng


class RandomPolicy:
    """Samples actions uniformly from ``env.action_space`` with its own seeded generator."""

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        self.env, self.action_space = env, env.action_space
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = policy_rng(self.env, self._seed, type(self).__name__)

    def act(self, obs: dict) -> np.ndarray:
        low, high = self.action_space.low, self.action_space.high
        return self.rng.uniform(low, high).astype(self.action_space.dtype)
