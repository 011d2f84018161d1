"""Controllers and benchmarks on the DIJE tasks (installed as ``dije_gym.baselines``).

Every controller has ``reset()`` and ``act(obs) -> action``.
"""

from dije_gym.baselines.babble import MotorBabbling
from dije_gym.baselines.random_policy import RandomPolicy

__all__ = ["MotorBabbling", "RandomPolicy"]
