"""Measures against the simulator's exact ground truth, shared by the benchmarks."""

from __future__ import annotations

import numpy as np

from dije_gym.labels import LABEL_ROBOT, LABEL_TOOL

# px/rad: a pixel whose exact |J|_F is below this does not move with the active joints.
MOVING_J = 1.0


def moving_mask(gt, labels: tuple[int, ...] = (LABEL_ROBOT,)) -> np.ndarray:
    """(H, W) bool: pixels of ``labels`` that the active joints move (|J_gt|_F > ``MOVING_J``)."""
    return np.isin(gt.labels, labels) & (np.linalg.norm(gt.jacobian, axis=(-2, -1)) > MOVING_J)


def moving_self_mask(gt) -> np.ndarray:
    """The robot's and its tool's moving pixels: what the self label should cover."""
    return moving_mask(gt, (LABEL_ROBOT, LABEL_TOOL))


def labelled_share(label: np.ndarray, part: np.ndarray) -> float:
    """The share of ``part``'s pixels that ``label`` covers (NaN where ``part`` is empty)."""
    count = part.sum()
    return float((label & part).sum() / count) if count else float("nan")


def iou(label: np.ndarray, reference: np.ndarray) -> float:
    """Intersection over union of a boolean ``label`` with the ``reference`` mask it should
    cover; NaN where the reference is empty. There no label can overlap it: a handful of stray
    pixels would score 0 and none NaN, so a frame without the reference (the arm out of view)
    says nothing of the overlap, and the benchmarks count its labelled pixels instead
    (``stray_pixels``)."""
    if not reference.any():
        return float("nan")
    return float((label & reference).sum() / (label | reference).sum())


def stray_pixels(label: np.ndarray, reference: np.ndarray) -> float:
    """The pixels ``label`` holds where the ``reference`` is empty (NaN where it is not): what
    ``iou`` leaves out."""
    return float("nan") if reference.any() else float(label.sum())


def j_error(J: np.ndarray, J_gt: np.ndarray, mask: np.ndarray) -> float:
    """Median relative error |J - J_gt|_F / |J_gt|_F over ``mask`` (NaN on an empty mask)."""
    if not mask.any():
        return float("nan")
    gt = J_gt[mask]
    return float(np.median(np.linalg.norm(J[mask] - gt, axis=(1, 2)) / np.linalg.norm(gt, axis=(1, 2))))
