"""``SelfPointTracker``: follows the user's self point (p_self) from frame to frame.

Adding the observed flow at the point each frame drifts away for good as soon as the flow
there is wrong once: a person passing in front, a limb moving faster than the flow method
can match, the image border (a tracker on flow alone lost the wrist by > 200 px in 2 of 3
episodes that way). Adding only the predicted flow J dq drifts with J's error instead. The
tracker fuses the two as a one-step Kalman filter on the displacement s of the point:

- prediction: s_pred = J(p) dq, with variance S = sum_j P_j(p) dq_j^2 + (rel_std |s_pred|)^2
  (px^2), where P is the estimator's variance p at the point: large while J is unknown. The
  second term is there because P alone is overconfident: the filter's p falls to ~1 px^2
  within ten frames of motion while J is still off by tens of percent (the measured median
  J error is 0.2-0.4), and a gate on P alone then rejects the true motion;
- measurement: s_obs solves s = flow(p + s) (the flow is defined at the current frame's
  pixels, so the point's new position is where the flow points back to it), iterated from
  s_pred; rejected when not finite, when the iteration does not settle within
  ``consistency_px`` (a forward-backward check in the backward flow: flow at p + s must
  lead back to p), or when it lies beyond ``gate`` standard deviations of the prediction
  (an innovation gate: the person's motion is not what the robot's joints predict);
- fusion: s = s_pred + S / (S + obs_var) (s_obs - s_pred).

While the robot stands still S = 0 and the flow cannot move the point, whatever moves in
front of it.

Flow alone still drifts: DIS underestimates the motion of a thin limb by a few hundredths of
a pixel a frame, which adds up to several pixels over an episode. Given the camera images,
the tracker therefore also anchors the point to its appearance ("template update with drift
correction", Matthews, Ishikawa & Baker 2004): a key patch around the point is matched
(normalised cross-correlation, sub-pixel peak) in a small window around the flow's estimate,
which it replaces when the match is good, also on frames whose flow the gate rejected (a
wrong prediction must not strand the point on the background; a person in front of it does
not match the key). When the match is poor while the flow was trusted, the appearance has
changed (the limb turned) and the key is taken anew, masked to the self label where at least
half of it is self (the background around a thin tool would drag the match): at the old key's
best match where that still correlates above ``rekey_score``, else at the flow's estimate.
Taking it at the match matters on thin tools: DIS lags a tool head's motion by a few percent
(its regularisation blends the head with the background around it), which keys taken at the
flow's estimate would add up frame by frame.
Between key updates the position does not drift.
"""

from __future__ import annotations

import cv2
import numpy as np

from dije_gym.flow import to_grey
from dije_gym.validation import check_count, check_number


def sample(field: np.ndarray, point: np.ndarray, scale: int = 1) -> np.ndarray:
    """Bilinear sample of ``field`` (H, W, ...) at the pixel (u, v); the nearest border pixel's
    neighbourhood outside (a point may sit on or just off the border). With ``scale`` s the
    field lies on a grid s times coarser than the image the point is in (``DIJEWrapper``'s
    working resolution): its cell (i, j) covers the image pixels s i .. s i + s - 1, centred on
    s i + (s - 1) / 2. The values are returned as stored (in the grid's units)."""
    height, width = field.shape[:2]
    offset = 0.5 * (scale - 1)
    u = min(max((float(point[0]) - offset) / scale, 0.0), width - 1.0)
    v = min(max((float(point[1]) - offset) / scale, 0.0), height - 1.0)
    u0, v0 = min(int(u), max(width - 2, 0)), min(int(v), max(height - 2, 0))
    fu, fv = u - u0, v - v0
    u1, v1 = min(u0 + 1, width - 1), min(v0 + 1, height - 1)
    top = (1 - fu) * field[v0, u0].astype(np.float64) + fu * field[v0, u1]
    bottom = (1 - fu) * field[v1, u0].astype(np.float64) + fu * field[v1, u1]
    return (1 - fv) * top + fv * bottom


def _peak(values: np.ndarray, i: int) -> float:
    """Sub-pixel offset of a maximum at ``i`` from the parabola through it and its neighbours."""
    if not 0 < i < len(values) - 1:
        return 0.0
    left, mid, right = float(values[i - 1]), float(values[i]), float(values[i + 1])
    denom = left - 2 * mid + right
    return 0.0 if denom >= 0 else 0.5 * (left - right) / denom


class SelfPointTracker:
    """Tracks one image point of the robot body with flow and the dense Jacobian.

    Args:
        width, height: image size, px.
        gate: innovation gate, in standard deviations of the predicted displacement.
        rel_std: relative standard deviation of the predicted displacement J dq beyond what
            the estimator's variance says (J's relative error).
        obs_var: variance of the observed flow at the point, px^2.
        consistency_px: largest residual |flow(p + s) - s| of an accepted measurement, px.
        iterations: fixed-point iterations for s_obs.
        key_radius: half-size of the key patch, px (0 turns the appearance anchor off).
        key_search: how far from the flow's estimate the key is searched, px.
        key_score: smallest normalised cross-correlation of a good match.
        rekey_score: smallest correlation of a match that still places the point when the
            key is taken anew (below it, the new key is taken where the flow says).
        scale: the fields (J, p, flow, label) come on a grid ``scale`` times coarser than the
            image (``DIJEWrapper``'s working resolution), in that grid's pixels; the point,
            the images and every parameter stay in image pixels.
    """

    def __init__(
        self,
        width: int,
        height: int,
        gate: float = 3.0,
        rel_std: float = 0.3,
        obs_var: float = 0.05,
        consistency_px: float = 0.5,
        iterations: int = 5,
        key_radius: int = 6,
        key_search: int = 6,
        key_score: float = 0.9,
        rekey_score: float = 0.6,
        scale: int = 1,
    ) -> None:
        self.width = check_count("width", width, "pixels")
        self.scale = check_count("scale", scale, "pixels")
        self.height = check_count("height", height, "pixels")
        self.gate = check_number("gate", gate, "standard deviations")
        self.rel_std = check_number("rel_std", rel_std, "relative", allow_low=True)
        self.obs_var = check_number("obs_var", obs_var, "px^2")
        self.consistency_px = check_number("consistency_px", consistency_px, "px")
        self.iterations = check_count("iterations", iterations, "iterations")
        self.key_radius = 0 if key_radius == 0 else check_count("key_radius", key_radius, "pixels")
        self.key_search = check_count("key_search", key_search, "pixels")
        self.key_score = check_number("key_score", key_score, "correlation")
        if self.key_score >= 1:
            raise ValueError(f"key_score must be below 1, got {key_score!r}")
        self.rekey_score = float(rekey_score)
        if not -1 <= self.rekey_score <= self.key_score:
            raise ValueError(f"rekey_score must be in [-1, key_score ({key_score})], got {rekey_score!r}")
        self.point = np.zeros(2)
        self.accepted = False
        self._key: np.ndarray | None = None
        self._key_mask: np.ndarray | None = None

    def reset(self, point, image: np.ndarray | None = None) -> None:
        """Start at the pixel (u, v) the user gave, in ``image`` (RGB or grey; the first key)."""
        point = np.asarray(point, np.float64)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"point must be a finite pixel (u, v), got {point!r}")
        self.point = point.copy()
        self.accepted = False
        self._key = None
        self._key_mask = None
        if image is not None and self.key_radius:
            self._take_key(to_grey(image))

    def field_at(self, field: np.ndarray, point: np.ndarray, power: int = 1) -> np.ndarray:
        """``field`` (on the ``scale`` grid) sampled at the image pixel ``point``, in image
        pixels: a quantity in px^power per unit (J and flow 1, a variance of J 2)."""
        return sample(field, point, self.scale) * float(self.scale) ** power

    def predict(self, J: np.ndarray, p: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
        """Predicted displacement (2,) px and its variance (px^2) from J (H, W, 2, Nj) and the
        estimator's variance p (H, W, Nj) of the frame before, at the current point."""
        dq = np.asarray(dq, np.float64)
        s_pred = self.field_at(J, self.point) @ dq
        variance = float(self.field_at(p, self.point, 2) @ (dq * dq)) + (self.rel_std**2) * float(
            s_pred @ s_pred
        )
        return s_pred, variance

    def update(
        self,
        flow: np.ndarray,
        s_pred: np.ndarray,
        variance: float,
        image: np.ndarray | None = None,
        label: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance one frame with the measured flow (H, W, 2) px and the current camera image
        (for the appearance anchor; optional); returns the new point. ``label`` (H, W), the
        self label, restricts a new key to the robot's own pixels, so that the background
        seen around a thin limb or tool does not drag the match."""
        s_obs = self._measure(flow, s_pred)
        if s_obs is not None:
            d2 = float(np.sum((s_obs - s_pred) ** 2))
            if d2 > self.gate**2 * (variance + self.obs_var):  # not what the joints explain
                s_obs = None
        self.accepted = s_obs is not None
        if s_obs is None:
            s = s_pred
        else:
            s = s_pred + variance / (variance + self.obs_var) * (s_obs - s_pred)
        self.point = self.point + s
        if image is not None and self.key_radius:
            # Flow the gate rejected may be right and J wrong (early on, or on a tool whose
            # passive joints J does not model): a good match of the key still moves the point,
            # so that a wrong prediction cannot strand it on the background. Only accepted
            # flow may take a new key.
            self._anchor(to_grey(image), rekey=self.accepted, label=label)
        return self.point.copy()

    def _window(self, grey: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The (2 half + 1)^2 patch centred on the point's pixel, and that pixel; None at the
        border."""
        c = np.rint(self.point).astype(int)
        if not (half <= c[0] < self.width - half and half <= c[1] < self.height - half):
            return None
        return grey[c[1] - half : c[1] + half + 1, c[0] - half : c[0] + half + 1], c

    def _take_key(self, grey: np.ndarray, label: np.ndarray | None = None) -> None:
        window = self._window(grey, self.key_radius)
        self._key = None if window is None else window[0].copy()
        self._key_mask = None
        if window is None:
            return
        self._key_offset = self.point - window[1]  # where the point lies in the key, sub-pixel
        if label is not None:
            # The key's pixels, read from the label's (possibly coarser) grid.
            rows, cols = (
                np.arange(c - self.key_radius, c + self.key_radius + 1) // self.scale for c in window[1][::-1]
            )
            mask = label[np.ix_(rows, cols)]
            # Half the key at least must be self: a mask of a few pixels matches anywhere.
            if mask.mean() >= 0.5 and not mask.all():
                self._key_mask = (mask > 0).astype(np.uint8)

    def _anchor(self, grey: np.ndarray, rekey: bool, label: np.ndarray | None = None) -> None:
        if self._key is None:
            if rekey:
                self._take_key(grey, label)
            return
        window = self._window(grey, self.key_radius + self.key_search)
        if window is None:
            return
        region, centre = window
        scores = cv2.matchTemplate(region, self._key, cv2.TM_CCOEFF_NORMED, mask=self._key_mask)
        iy, ix = np.unravel_index(int(np.argmax(scores)), scores.shape)
        score = float(scores[iy, ix]) if np.isfinite(scores[iy, ix]) else -np.inf
        if score < self.key_score and not rekey:
            return
        if score >= self.rekey_score:
            offset = (
                np.array([ix + _peak(scores[iy, :], ix), iy + _peak(scores[:, ix], iy)]) - self.key_search
            )
            self.point = centre + offset + self._key_offset
        if score < self.key_score:
            # The appearance changed (the limb turned, the background behind a tool moved): a
            # new key, where the old one still matches fairly (the flow lags a thin tool's
            # motion by a few percent, which new keys taken at the flow's estimate would
            # accumulate), else where the flow says.
            self._take_key(grey, label)

    def _measure(self, flow: np.ndarray, s_pred: np.ndarray) -> np.ndarray | None:
        s = np.asarray(s_pred, np.float64)
        for _ in range(self.iterations):
            s = self.field_at(flow, self.point + s)
            if not np.all(np.isfinite(s)):
                return None
        target = self.point + s
        if not (0 <= target[0] <= self.width - 1 and 0 <= target[1] <= self.height - 1):
            return None  # the point left the view: no flow measures it
        if np.linalg.norm(self.field_at(flow, target) - s) > self.consistency_px:
            return None
        return s
