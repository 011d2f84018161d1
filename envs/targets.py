"""Where targets come from: pixels the tracked point can reach, inside the image margin.

The env supplies the projection (kinematic, or simulated where passive joints move with the
active ones); these functions draw the candidates from the env's ``np_random``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

# Draws per centre before the next centre (or the error) is tried.
DRAWS = 100


class NoTargetError(RuntimeError):
    """No draw put a target where the task accepts one (inside the margin, far enough from the
    tracked point)."""


def in_margin(uv: np.ndarray, width: int, height: int, margin: float) -> bool:
    """Is pixel ``uv`` at least ``margin`` (image fraction) inside every image edge?"""
    mu, mv = margin * width, margin * height
    return bool(mu <= uv[0] <= width - 1 - mu and mv <= uv[1] <= height - 1 - mv)


def joint_space_target(
    rng: np.random.Generator,
    centres: Iterable[np.ndarray],
    joint_range: np.ndarray,
    spread: float,
    project: Callable[[np.ndarray], np.ndarray],
    accept: Callable[[np.ndarray], bool],
) -> np.ndarray | None:
    """The pixel ``project(q)`` of joint angles q drawn uniformly within ``spread`` rad of
    each centre in turn (clipped to ``joint_range`` (Nj, 2)), then anywhere in the range, the
    first that ``accept``s; None where no draw does.

    The whole range comes last because an arm can end up where nothing near it, nor near the
    task posture, shows the point inside the margin: a redefined site that came into view at
    the edge of the image, after the arm wandered far from a posture that does not show it."""
    boxes = [
        (np.maximum(joint_range[:, 0], centre - spread), np.minimum(joint_range[:, 1], centre + spread))
        for centre in centres
    ]
    for lo, hi in [*boxes, (joint_range[:, 0], joint_range[:, 1])]:
        for _ in range(DRAWS):
            uv = project(rng.uniform(lo, hi))
            if accept(uv):
                return uv.astype(np.float32)
    return None


def line_target(
    rng: np.random.Generator,
    lines: Iterable[tuple[np.ndarray, np.ndarray]],
    offsets: tuple[float, float],
    min_offset: float,
    project: Callable[[np.ndarray], np.ndarray],
    accept: Callable[[np.ndarray], bool],
) -> np.ndarray | None:
    """The pixel of a world point ``origin + t direction`` on each line in turn, t drawn
    uniformly from ``offsets`` (m) with |t| >= ``min_offset``, the first that ``accept``s."""
    for origin, direction in lines:
        for _ in range(DRAWS):
            t = rng.uniform(*offsets)
            if abs(t) < min_offset:
                continue
            uv = project(origin + t * direction)
            if accept(uv):
                return uv.astype(np.float32)
    return None
