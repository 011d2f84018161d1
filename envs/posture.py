"""The reset posture: the task's keyframe, or, where the tracked point is not in view there
(a user's tool that points out of the image), the nearest posture of the active joints
that shows it inside the target margin."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# Postures drawn uniformly over the active joints' range when the keyframe does not show the
# point; they are tried nearest to the keyframe first.
DRAWS = 2000
# The expensive test (a simulated settle, a collision check) runs on at most this many.
CHECKED = 40


def fit_posture(
    start: np.ndarray,
    joint_range: np.ndarray,
    shows: Callable[[np.ndarray], bool],
    accept: Callable[[np.ndarray], bool],
    seed: int = 0,
) -> np.ndarray | None:
    """``start`` (Nj,) rad where ``shows(start)`` (a cheap kinematic test) and ``accept(start)``
    (the exact one) hold; else the nearest of ``DRAWS`` seeded draws within ``joint_range``
    (Nj, 2) for which both hold; None where none does. Seeded, so one task always gets one
    posture."""
    if shows(start) and accept(start):
        return start
    draws = np.random.default_rng(seed).uniform(joint_range[:, 0], joint_range[:, 1], (DRAWS, len(start)))
    order = np.argsort(np.linalg.norm(draws - start, axis=1))
    candidates = [q for q in draws[order] if shows(q)][:CHECKED]
    return next((q for q in candidates if accept(q)), None)
