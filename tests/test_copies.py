"""``copy.deepcopy`` and pickling carry the whole state: a copy steps bit-identically."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import dije_gym


def _same_steps(original, copies, steps: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for k in range(steps):
        action = rng.uniform(-1, 1, original.action_space.shape)
        obs, reward, *_, info = original.step(action)
        for other in copies:
            obs2, reward2, *_, info2 = other.step(action)
            for key in obs:
                np.testing.assert_array_equal(obs[key], obs2[key], err_msg=f"{key} at step {k}")
            assert reward == reward2 and info["p_self"].tolist() == info2["p_self"].tolist()


@pytest.mark.parametrize("task", ["DIJE/Reach-v0", "DIJE/Vacuum-v0"])
def test_env_copy_mid_episode_steps_like_the_original(task):
    env = gym.make(task, distractor="walk", retarget_every=20)
    env.reset(seed=4)
    _same_steps(env, [], 7)  # mid-episode, with the person walking
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    _same_steps(env, copies, 50)  # crosses two retargets: np_random is carried too
    for e in (env, *copies):
        e.close()


def test_env_copy_is_independent_of_the_original():
    env = gym.make("DIJE/Reach-v0")
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    before = twin.unwrapped.data.qpos.copy()
    env.step(np.ones(4, np.float32))
    np.testing.assert_array_equal(twin.unwrapped.data.qpos, before)
    assert twin.unwrapped.data is not env.unwrapped.data


def test_copy_before_reset_still_needs_a_reset():
    twin = copy.deepcopy(gym.make("DIJE/Reach-v0").unwrapped)
    with pytest.raises(RuntimeError, match="reset"):
        twin.step(np.zeros(4, np.float32))


def test_wrapper_copy_carries_the_estimate():
    env = dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0", distractor="walk"), flow="dis")
    env.reset(seed=2)
    _same_steps(env, [], 20, seed=1)
    twin = copy.deepcopy(env)
    assert np.abs(twin.estimator.J).max() > 0  # learnt, not a fresh wrapper
    np.testing.assert_array_equal(twin.estimator.J, env.estimator.J)
    _same_steps(env, [twin], 50, seed=2)
    env.close()
    twin.close()


def test_wrapper_copy_steps_alike_after_an_unseeded_reset():
    """The next episode, reset without a seed (as vector envs do), too: the clustering's seed
    is spawned from the env's SeedSequence, which the copy carries with its bits."""
    env = dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0", distractor="walk"), flow="dis_changed", scale=2)
    env.reset(seed=0)
    _same_steps(env, [], 5)
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for e in (env, *copies):
        e.reset()
    _same_steps(env, copies, 40, seed=1)  # past the first clustering (frame 15)
    for e in (env, *copies):
        e.close()


def test_wrapper_copy_carries_the_full_covariance():
    env = dije_gym.DIJEWrapper(
        gym.make("DIJE/Reach-v0", distractor="walk"),
        flow="dis_changed",
        scale=2,
        estimator_kwargs={"covariance": "full"},
    )
    env.reset(seed=2)
    _same_steps(env, [], 15, seed=1)
    twin = copy.deepcopy(env)
    assert np.abs(twin.estimator.P[..., 0, 1]).max() > 0  # the joints' directions told apart
    np.testing.assert_array_equal(twin.estimator.P, env.estimator.P)
    _same_steps(env, [twin], 20, seed=2)
    env.close()
