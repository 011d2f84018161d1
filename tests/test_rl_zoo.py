"""RL Zoo on the DIJE tasks: the shipped hyperparameter files agree with ``train.HYPERPARAMS``
and ``make_rl_env``, and a tiny ``rl_zoo3.train`` run saves a model that ``rl_zoo3.enjoy``
replays."""

import subprocess
import sys

import pytest
import yaml

from dije_gym.baselines.rl import ALGOS, ZOO_CONF
from dije_gym.baselines.rl.observations import TASK_KWARGS
from dije_gym.baselines.rl.train import HYPERPARAMS
from dije_gym.tasks import TASKS

# The zoo's own keys, which HYPERPARAMS (model arguments) does not hold.
ZOO_KEYS = ("n_timesteps", "policy", "env_wrapper", "env_kwargs", "noise_type")


@pytest.mark.parametrize("algo", ALGOS)
def test_the_zoo_files_hold_the_projects_hyperparameters_for_every_task(algo):
    conf = yaml.safe_load(ZOO_CONF[algo].read_text())
    assert sorted(conf) == sorted(TASKS.values())
    for entry in conf.values():
        assert {k: v for k, v in entry.items() if k not in ZOO_KEYS} == HYPERPARAMS[algo]
        assert entry["policy"] == "MlpPolicy"
        assert entry["env_wrapper"] == [{"dije_gym.baselines.rl.wrap_rl_env": {"obs_set": "dije"}}]
        assert entry["env_kwargs"] == {"max_episode_steps": 200, "distractor": "walk", **TASK_KWARGS}


def _zoo(module: str, *args: str, cwd) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", f"rl_zoo3.{module}", "--algo", "sac", "--env", "DIJE/Reach-v0"]
    command += ["--gym-packages", "dije_gym", "--num-threads", "1", *args]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=240)


def test_rl_zoo_trains_and_enjoy_replays(tmp_path):
    # learning_starts 200 of the 300 steps: the run takes gradient steps too
    conf = ["--conf-file", str(ZOO_CONF["sac"]), "--hyperparams", "learning_starts:200"]
    out = _zoo("train", *conf, "-n", "300", "-f", "logs", "--seed", "0", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / "logs" / "sac" / "DIJE-Reach-v0_1"
    assert (run / "DIJE-Reach-v0.zip").is_file()
    assert "wrap_rl_env" in (run / "DIJE-Reach-v0" / "config.yml").read_text()  # enjoy reads it
    out = _zoo("enjoy", "-f", "logs", "-n", "50", "--no-render", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Loading logs/sac/DIJE-Reach-v0_1/DIJE-Reach-v0.zip" in out.stdout
