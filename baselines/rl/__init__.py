"""Stable-Baselines3 on the DIJE tasks: observation sets (``observations``) and training and
evaluation (``train``). ``OBS_SETS`` and ``ALGOS`` are the names the CLI and ``bench rl`` take."""

from dije_gym.baselines.rl.observations import OBS_SETS, make_rl_env
from dije_gym.baselines.rl.train import ALGOS

__all__ = ["ALGOS", "OBS_SETS", "make_rl_env"]
