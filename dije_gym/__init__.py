"""dije_gym: DIJE (dense image Jacobian estimation) on a simulated humanoid, for Gymnasium.

Importing the package registers ``DIJE/Reach-v0``, ``DIJE/Rake-v0`` and ``DIJE/Vacuum-v0`` and
picks a headless OpenGL backend for MuJoCo when none is set (see ``dije_gym._gl``).
"""

from dije_gym._gl import choose_backend

choose_backend()

from gymnasium.envs.registration import register, registry  # noqa: E402

from dije_gym.labels import (  # noqa: E402
    LABEL_BACKGROUND,
    LABEL_DISTRACTOR,
    LABEL_NAMES,
    LABEL_ROBOT,
    LABEL_TOOL,
)

__version__ = "0.1.0"

for _name, _entry in (
    ("Reach", "dije_gym.envs.reach:ReachEnv"),
    ("Rake", "dije_gym.envs.rake:RakeEnv"),
    ("Vacuum", "dije_gym.envs.vacuum:VacuumEnv"),
):
    if f"DIJE/{_name}-v0" not in registry:
        register(id=f"DIJE/{_name}-v0", entry_point=_entry, max_episode_steps=600)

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
