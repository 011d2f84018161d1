"""Stable-Baselines3 on the DIJE tasks: observation sets (``observations``) and training and
evaluation (``train``). ``OBS_SETS`` and ``ALGOS`` are the names the CLI and ``bench rl`` take.

``make_rl_env(task, obs_set)`` is the env an SB3 agent trains on with its default arguments;
``wrap_rl_env`` applies the same observation to a ``gym.make`` env (RL Zoo's ``env_wrapper``);
``ZOO_CONF`` maps each algorithm to its shipped RL Zoo hyperparameter file."""

from pathlib import Path

from dije_gym.baselines.rl.observations import OBS_SETS, make_rl_env, transition_bytes, wrap_rl_env
from dije_gym.baselines.rl.train import ALGOS

ZOO_CONF: dict[str, Path] = {algo: Path(__file__).parent / "zoo" / f"{algo}.yml" for algo in ALGOS}

__all__ = ["ALGOS", "OBS_SETS", "ZOO_CONF", "make_rl_env", "transition_bytes", "wrap_rl_env"]
