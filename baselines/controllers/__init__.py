"""Scripted controllers: every one has ``reset()`` and ``act(obs) -> action``.

``CONTROLLERS`` names the ones the benchmarks and the CLI know; ``make_controller`` builds one
by name with its exploration seeded.
"""

from __future__ import annotations

import gymnasium as gym

from dije_gym.baselines.controllers.babble import MotorBabbling
from dije_gym.baselines.controllers.random_policy import RandomPolicy
from dije_gym.baselines.controllers.servo import DIJEServo, ImageJacobianServo, OracleServo
from dije_gym.baselines.controllers.sparse import BroydenServo, SparseKalmanServo

CONTROLLERS: dict[str, type] = {
    "dije": DIJEServo,
    "oracle": OracleServo,
    "broyden": BroydenServo,
    "sparse_kf": SparseKalmanServo,
    "random": RandomPolicy,
}


def make_controller(name: str, env: gym.Env, seed: int | None = None, **kwargs):
    """The controller registered as ``name`` on ``env`` (a wrapped env for the DIJE servos)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name](env, seed=seed, **kwargs)


__all__ = [
    "CONTROLLERS",
    "BroydenServo",
    "DIJEServo",
    "ImageJacobianServo",
    "MotorBabbling",
    "OracleServo",
    "RandomPolicy",
    "SparseKalmanServo",
    "make_controller",
]
