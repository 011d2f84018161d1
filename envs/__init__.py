"""The DIJE MuJoCo tasks (installed as ``dije_gym.envs``).

Importing this package picks MuJoCo's OpenGL backend (``_gl.choose_backend``) before anything
imports ``mujoco``: the core (``dije_gym``) never does, so the estimator runs where no OpenGL
works. ``TASKS`` maps the short task names the CLI and the benchmarks use to the gym ids that
``dije_gym`` registers.
"""

from dije_gym.envs._gl import choose_backend

choose_backend()

from dije_gym.envs.distractor import DISTRACTOR_MODES  # noqa: E402
from dije_gym.envs.rake import RakeEnv  # noqa: E402
from dije_gym.envs.reach import ReachEnv  # noqa: E402
from dije_gym.envs.servo_env import ServoEnv  # noqa: E402
from dije_gym.envs.vacuum import VacuumEnv  # noqa: E402
from dije_gym.tasks import TASKS, task_id  # noqa: E402

__all__ = ["DISTRACTOR_MODES", "TASKS", "RakeEnv", "ReachEnv", "ServoEnv", "VacuumEnv", "task_id"]
