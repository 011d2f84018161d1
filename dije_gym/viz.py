"""Pictures of DIJE quantities, in the style of the paper's figures (RGB uint8 images)."""

from __future__ import annotations

import cv2
import numpy as np

from dije_gym.labels import LABEL_DISTRACTOR, LABEL_ROBOT, LABEL_TOOL

SELF_COLOUR = (255, 40, 40)  # the paper's red + at p_self
TARGET_COLOUR = (40, 255, 40)  # the paper's green x at p_target
LABEL_COLOURS = {LABEL_ROBOT: (230, 60, 60), LABEL_TOOL: (240, 200, 40), LABEL_DISTRACTOR: (60, 110, 240)}


def vectors_to_hsv(vectors: np.ndarray, max_magnitude: float | None = None) -> np.ndarray:
    """(H, W, 2) vectors -> RGB: hue = direction, value = magnitude (the paper's Fig. 2).

    ``max_magnitude`` sets full brightness; by default the 99th percentile of the magnitudes.
    """
    vectors = np.nan_to_num(vectors.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    mag, ang = cv2.cartToPolar(vectors[..., 0], vectors[..., 1], angleInDegrees=True)
    if max_magnitude is None:
        max_magnitude = float(np.percentile(mag, 99)) if mag.any() else 1.0
    hsv = np.empty(vectors.shape[:2] + (3,), np.uint8)
    hsv[..., 0] = (ang / 2).astype(np.uint8)
    hsv[..., 1] = 255
    hsv[..., 2] = np.clip(255 * mag / max(max_magnitude, 1e-12), 0, 255).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def overlay_labels(image: np.ndarray, labels: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Tint labelled pixels (robot red, tool yellow, distractor blue) over an RGB image."""
    out = image.astype(np.float32)
    for label, colour in LABEL_COLOURS.items():
        mask = labels == label
        out[mask] = (1 - alpha) * out[mask] + alpha * np.asarray(colour, np.float32)
    return out.astype(np.uint8)


def draw_markers(image: np.ndarray, p_self, p_target) -> np.ndarray:
    """The paper's overlay: + at p_self, x at p_target (a copy; ``None`` skips a marker)."""
    frame = image.copy()
    size = max(8, image.shape[1] // 20)
    for point, colour, marker in (
        (p_self, SELF_COLOUR, cv2.MARKER_CROSS),
        (p_target, TARGET_COLOUR, cv2.MARKER_TILTED_CROSS),
    ):
        if point is not None and np.all(np.isfinite(point)):
            u, v = np.rint(np.asarray(point, np.float64)).astype(int)
            cv2.drawMarker(frame, (int(u), int(v)), colour, marker, size, 2)
    return frame


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """Write ``text`` on a dark band across the top of the image (a copy)."""
    frame = image.copy()
    scale = max(0.4, image.shape[1] / 700)
    (_, text_h), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    band = text_h + baseline + 6
    frame[:band] = (0.35 * frame[:band]).astype(np.uint8)
    cv2.putText(
        frame, text, (4, text_h + 3), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA
    )
    return frame
