"""The depth-and-segmentation renders that ground truth needs, kept for one frame.

Flow occlusion at frame k needs frame k-1's depth and segmentation too. They are rendered
from the stored previous poses, or reused when ``ground_truth()`` ran on the previous frame,
so calling it every frame costs one such render, not two.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dije_gym.envs.physics import FramePoses

Render = Callable[[FramePoses | None], tuple[np.ndarray, np.ndarray]]


class DepthCache:
    """``get(frame, ...)``: the (depth, body id) render of ``frame``, from the cache when it
    holds it; ``render(poses)`` renders the poses given (None: the current ones)."""

    def __init__(self, render: Render) -> None:
        self._render = render
        self._frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def clear(self) -> None:
        self._frames = {}

    def get(self, frame: int, current: int, poses: FramePoses | None) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``frame``'s render, ``current`` the env's frame (older entries are dropped)."""
        if frame < 0:  # before the first frame: the scene stood as it was at reset
            frame, poses = 0, None
        if frame not in self._frames:
            self._frames = {k: v for k, v in self._frames.items() if k >= current - 1}
            self._frames[frame] = self._render(poses)
        return self._frames[frame]
