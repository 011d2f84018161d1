"""SB3's SAC, TD3 and PPO with their default arguments train on every RL observation set within
4 GiB: the buffer they allocate (SAC / TD3: 1e6 transitions) and the process's peak memory.

Each case runs in its own process (``python tests/test_rl_defaults.py ALGO OBS_SET``), so that
its peak RSS is its own. numpy commits a buffer's zero pages only when they are written, so
the peak RSS of a short run understates a full buffer: the bound is peak RSS plus the bytes the
buffer allocated, as if every page were written.
"""

import json
import resource
import subprocess
import sys

import numpy as np
import pytest

from dije_gym.baselines.rl import OBS_SETS, transition_bytes

LIMIT = 4 * 2**30
STEPS = 256  # SAC and TD3 (learning_starts 100 by default): 156 gradient steps
# PPO collects n_steps (2048 by default) before its first update: ~10 s on the bare task, which
# it learns on with every default, and ~60 s with DIJE on a CI core, so on the DIJE sets it
# learns with n_steps=256, one rollout and one default update (10 epochs of 64); their
# default-size rollout buffer is allocated and counted separately.
PPO_LEARN_N_STEPS = 256


def _nbytes(value: object) -> int:
    if isinstance(value, np.ndarray):
        return value.nbytes
    if isinstance(value, dict):
        return sum(_nbytes(v) for v in value.values())
    return 0


def buffer_nbytes(model) -> int:
    """Bytes of every array in the model's replay or rollout buffer."""
    buffer = model.replay_buffer if hasattr(model, "replay_buffer") else model.rollout_buffer
    return sum(_nbytes(v) for v in vars(buffer).values())


def run_case(algo: str, obs_set: str) -> dict:
    """Build the default model on ``make_rl_env``, learn, and report its buffer and peak RSS."""
    import stable_baselines3 as sb3
    import torch

    from dije_gym.baselines.rl import make_rl_env

    torch.set_num_threads(1)  # one core a case, as in the rest of the suite
    env = make_rl_env("reach", obs_set)
    policy = "MultiInputPolicy" if obs_set == "dije_maps" else "MlpPolicy"
    cls = getattr(sb3, algo.upper())
    model = cls(policy, env, verbose=0, seed=0)
    buffer, size = buffer_nbytes(model), model.n_steps if algo == "ppo" else model.buffer_size
    if algo == "ppo" and obs_set != "privileged":
        model = cls(policy, env, verbose=0, seed=0, n_steps=PPO_LEARN_N_STEPS)
    model.learn(STEPS)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {"buffer_bytes": buffer, "buffer_size": size, "peak_rss": peak, "steps": model.num_timesteps}


@pytest.mark.parametrize("obs_set", OBS_SETS)
@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_default_arguments_train_within_4_gib(algo, obs_set):
    out = subprocess.run(
        [sys.executable, __file__, algo, obs_set],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    case = json.loads(out.stdout.strip().splitlines()[-1])
    print(algo, obs_set, case)
    assert case["steps"] >= STEPS
    if algo == "ppo":
        assert case["buffer_size"] == 2048
        assert obs_set != "privileged" or case["steps"] == 2048  # one default rollout, then its update
    else:  # the docs' table: transition_bytes is what SB3 allocates per transition
        assert case["buffer_size"] == 1_000_000
        assert case["buffer_bytes"] == 1_000_000 * transition_bytes(obs_set)
    assert case["peak_rss"] < LIMIT
    assert case["peak_rss"] + case["buffer_bytes"] < LIMIT


if __name__ == "__main__":
    print(json.dumps(run_case(sys.argv[1], sys.argv[2])))
