"""The DIJE MuJoCo tasks (installed as ``dije_gym.envs``)."""

from dije_gym.envs.distractor import DISTRACTOR_MODES
from dije_gym.envs.rake import RakeEnv
from dije_gym.envs.reach import ReachEnv
from dije_gym.envs.servo_env import ServoEnv
from dije_gym.envs.vacuum import VacuumEnv

__all__ = ["DISTRACTOR_MODES", "RakeEnv", "ReachEnv", "ServoEnv", "VacuumEnv"]
