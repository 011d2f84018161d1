"""Everything built on the DIJE tasks (installed as ``dije_gym.baselines``), in three rooms:

- ``controllers``: scripted policies with ``reset()`` and ``act(obs) -> action`` and their
  registry (``CONTROLLERS``, ``make_controller``); ``controllers.motions`` drives the arm for
  the estimator benchmark;
- ``rl``: Stable-Baselines3 training on the tasks (observation sets, algorithms, ``train``);
- ``bench``: the benchmark commands, their tables and figures, and the demo.

``runner`` is the one episode loop all of them measure with; ``cli`` is the ``dije-gym``
command on top. The controllers are re-exported here, so ``dije_gym.baselines.DIJEServo``
works.
"""

from dije_gym.baselines.controllers import (
    BroydenServo,
    DIJEServo,
    ImageJacobianServo,
    MotorBabbling,
    OracleServo,
    RandomPolicy,
    SparseKalmanServo,
)

__all__ = [
    "BroydenServo",
    "DIJEServo",
    "ImageJacobianServo",
    "MotorBabbling",
    "OracleServo",
    "RandomPolicy",
    "SparseKalmanServo",
]
