"""dije_gym: DIJE (dense image Jacobian estimation) on a simulated humanoid, for Gymnasium.

Importing the package registers ``DIJE/Reach-v0``, ``DIJE/Rake-v0`` and ``DIJE/Vacuum-v0``.
It imports neither mujoco nor OpenGL: the core (estimator, flow, self-recognition, tracking,
the wrapper) runs on a real robot's camera; the simulator and its OpenGL backend load with the
first env (``dije_gym.envs``).
"""

from dije_gym.labels import (
    LABEL_BACKGROUND,
    LABEL_DISTRACTOR,
    LABEL_NAMES,
    LABEL_ROBOT,
    LABEL_TOOL,
)
from dije_gym.tasks import register_tasks

__version__ = "0.2.0"

register_tasks()

_LAZY = {
    "DIJEWrapper": "dije_gym.wrapper",
    "DenseJacobianEstimator": "dije_gym.estimator",
    "SelfRecognizer": "dije_gym.self_recognition",
    "MotionGate": "dije_gym.self_recognition",
    "make_flow": "dije_gym.flow",
}


def __getattr__(name: str):
    """The DIJE core on first use: it compiles numba kernels, which env-only users skip."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'dije_gym' has no attribute {name!r}")


__all__ = [
    "DIJEWrapper",
    "DenseJacobianEstimator",
    "SelfRecognizer",
    "MotionGate",
    "make_flow",
    "LABEL_BACKGROUND",
    "LABEL_DISTRACTOR",
    "LABEL_NAMES",
    "LABEL_ROBOT",
    "LABEL_TOOL",
    "__version__",
]
