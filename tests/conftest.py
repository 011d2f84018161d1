import gymnasium as gym
import mujoco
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


def kinematic_derivative(env, measure, eps: float = 1e-6) -> np.ndarray:
    """Central differences of ``measure(data)`` over each active joint, every other joint held
    (kinematics only, no physics): an array (..., Nj)."""
    u = env.unwrapped
    scratch = mujoco.MjData(u.model)
    columns = []
    for adr in u.physics.qpos_index(u.active_joints):
        values = []
        for sign in (1, -1):
            scratch.qpos[:] = u.data.qpos
            scratch.mocap_pos[:], scratch.mocap_quat[:] = u.data.mocap_pos, u.data.mocap_quat
            scratch.qpos[adr] += sign * eps
            mujoco.mj_kinematics(u.model, scratch)
            mujoco.mj_camlight(u.model, scratch)
            values.append(measure(scratch))
        columns.append((values[0] - values[1]) / (2 * eps))
    return np.stack(columns, axis=-1)
