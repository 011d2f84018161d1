"""The paper's process figure (Fig. 2): flow and each column of J in HSV (hue = direction,
value = magnitude), the k-means cluster map in shades of red (self clusters brightest), and
the self label over the camera image."""

from __future__ import annotations

import numpy as np

from dije_gym.self_recognition import SelfRecognizer
from dije_gym.viz import caption, vectors_to_hsv

FLOW_SCALE = 8.0  # px/frame at full brightness
J_SCALE = 400.0  # px/rad at full brightness


def cluster_map(J: np.ndarray, recognizer: SelfRecognizer, evidence: np.ndarray | None = None) -> np.ndarray:
    """Each pixel coloured by its nearest k-means centre: shades of red, self clusters bright."""
    height, width = J.shape[:2]
    out = np.zeros((height, width, 3), np.uint8)
    _, evaluations, self_clusters = recognizer.snapshot()
    index = recognizer.clusters(J, evidence)
    if index is None:
        return out
    order = np.argsort(evaluations)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    shade = (40 + 160 * rank / max(len(order) - 1, 1)).astype(np.uint8)
    out[..., 0] = shade[index]
    self_pixels = self_clusters[index]
    out[self_pixels] = (255, 220, 220)
    return out


def process_frame(
    image: np.ndarray,
    flow: np.ndarray,
    J: np.ndarray,
    recognizer: SelfRecognizer,
    label: np.ndarray,
    evidence: np.ndarray | None = None,
) -> np.ndarray:
    """One frame of the figure: the label, flow and cluster panels over one panel per joint
    (camera size each; rows padded to the longer one)."""
    overlay = image.copy()
    overlay[label.astype(bool)] = (0.5 * overlay[label.astype(bool)] + (127, 0, 0)).astype(np.uint8)
    top = [
        caption(overlay, "self label S_D"),
        caption(vectors_to_hsv(flow, FLOW_SCALE), "flow U_D"),
        caption(cluster_map(J, recognizer, evidence), "k-means clusters"),
    ]
    columns = [caption(vectors_to_hsv(J[..., j], J_SCALE), f"J_D column {j}") for j in range(J.shape[-1])]
    blank = np.zeros_like(image)
    row1 = top + [blank] * max(0, len(columns) - len(top))
    row2 = columns + [blank] * max(0, len(top) - len(columns))
    return np.vstack([np.hstack(row1), np.hstack(row2)])
