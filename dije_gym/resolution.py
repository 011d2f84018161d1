"""The DIJE pipeline's working resolution: images and flow onto a grid ``scale`` times coarser
than the camera's, and fields back onto the camera's pixels.

Grid cell (i, j) covers the image pixels s i .. s i + s - 1 (rows) and s j .. s j + s - 1
(columns), centred on s i + (s - 1) / 2 (``tracking.sample`` reads a grid field at an image
point in the same convention). Flow and J on the grid are in the grid's pixels: an image
displacement of d px is d / s grid px.
"""

from __future__ import annotations

import inspect

import cv2
import numpy as np

from dije_gym.estimator import DenseJacobianEstimator
from dije_gym.self_recognition import SelfRecognizer
from dije_gym.validation import is_int

# Arguments that the grid divides by s^2: the estimator's Kalman variances (px^2) and the
# pixels k-means samples (the same share of the image).
GRID_ARGUMENTS: dict[type, tuple[str, ...]] = {
    DenseJacobianEstimator: ("q", "r", "p0", "p_max"),
    SelfRecognizer: ("sample",),
}

# The smallest working image side, px: DIS flow's patches (8 px) and k-means need room.
MIN_SIDE = 16


def check_scale(scale, height: int, width: int) -> int:
    """``scale`` as an int that divides the image into a grid of at least ``MIN_SIDE`` cells a
    side; ValueError naming the valid choices otherwise."""
    if min(height, width) < MIN_SIDE:
        raise ValueError(
            f"a {width}x{height} image is too small for the DIJE pipeline: it needs at least "
            f"{MIN_SIDE} px a side"
        )
    valid = [s for s in range(1, min(height, width) // MIN_SIDE + 1) if height % s == 0 and width % s == 0]
    if not is_int(scale) or int(scale) not in valid:
        raise ValueError(
            f"scale must divide the {width}x{height} image into a grid of at least {MIN_SIDE} cells a "
            f"side; valid: {', '.join(map(str, valid))}; got {scale!r}"
        )
    return int(scale)


def grid_kwargs(cls: type, kwargs: dict | None, scale: int) -> dict:
    """Arguments of ``cls`` (``DenseJacobianEstimator`` or ``SelfRecognizer``) given for the
    camera's pixels, for one working on the grid: ``GRID_ARGUMENTS`` divided by s^2, defaults
    included.

    The estimator's filter is homogeneous in its variances q, r, p0 and p_max, so its gains,
    and J in image px/rad, are what they would be on the camera's pixels, and p times s^2 is
    the image's variance of J. k-means samples the same share of the image. (The evidence and
    the motion gate's thresholds, in px^2 of motion energy, act on the grid's pixels, where a
    motion's energy is 1 / s^2 of the image's.) Values that are not numbers are passed on for
    ``cls`` to reject."""
    kwargs = dict(kwargs or {})
    if scale == 1:
        return kwargs
    defaults = inspect.signature(cls).parameters
    for name in GRID_ARGUMENTS[cls]:
        default = defaults[name].default
        value = kwargs.get(name, default)
        if is_int(default):  # a count of pixels
            if is_int(value):
                kwargs[name] = max(int(value) // scale**2, 1)
        elif is_int(value) or isinstance(value, (float, np.floating)):
            kwargs[name] = float(value) / scale**2
    return kwargs


def downsample_image(image: np.ndarray, scale: int) -> np.ndarray:
    """``image`` (H, W[, C]) averaged over s x s cells (the camera a coarser sensor would be)."""
    if scale == 1:
        return image
    height, width = image.shape[:2]
    return cv2.resize(image, (width // scale, height // scale), interpolation=cv2.INTER_AREA)


def downsample_flow(flow: np.ndarray, scale: int) -> np.ndarray:
    """Flow (H, W, 2) image px onto the grid, in grid px: the cell mean over s; NaN where
    any pixel of the cell is NaN (a cell partly occluded has no exact flow)."""
    if scale == 1:
        return flow
    height, width = flow.shape[:2]
    cells = flow.reshape(height // scale, scale, width // scale, scale, 2)
    return (cells.mean(axis=(1, 3)) / scale).astype(np.float32)


def upsample(field: np.ndarray, scale: int) -> np.ndarray:
    """A grid field (h, w, ...) on the image's pixels (s h, s w, ...), each cell's value
    repeated over its pixels (values unchanged: multiply by s for px units)."""
    if scale == 1:
        return field
    return np.repeat(np.repeat(field, scale, axis=0), scale, axis=1)
