"""Controllers and benchmarks on the DIJE tasks (installed as ``dije_gym.baselines``).

Every controller has ``reset()`` and ``act(obs) -> action``.
"""

from dije_gym.baselines.babble import MotorBabbling
from dije_gym.baselines.random_policy import RandomPolicy
from dije_gym.baselines.servo import DIJEServo, ImageJacobianServo, OracleServo
from dije_gym.baselines.sparse import BroydenServo, SparseKalmanServo

__all__ = [
    "BroydenServo",
    "DIJEServo",
    "ImageJacobianServo",
    "MotorBabbling",
    "OracleServo",
    "RandomPolicy",
    "SparseKalmanServo",
]
