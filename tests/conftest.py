import gymnasium as gym
import numpy as np
import pytest

import dije_gym  # noqa: F401  (registers the envs)


@pytest.fixture
def make_reach():
    envs = []

    def make(**kwargs):
        env = gym.make("DIJE/Reach-v0", **kwargs)
        envs.append(env)
        return env

    yield make
    for env in envs:
        env.close()


def rollout(env, seed: int, steps: int, action_seed: int = 0):
    """Observations of a seeded episode under seeded random actions."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(obs)
    return out
