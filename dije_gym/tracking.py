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

A person walking behind a thin tool's tip is what loses the point (docs/servo.md): the key
around the tip is mostly background, so it stops matching when the person passes, and a new
key taken then is mostly person, matches the person's motion the next frame and drags the
point along. So a new key is taken only on a frame the point moved at least ``key_motion``
(where it stood still, the appearance changed behind it, not by its turning), and masked to
the pixels whose flow moved with the point (the tool around it; not the background, not the
person). And DIS's flow at a thin tip that the still test zeroed (the frames around the point
changed less than DIS's blended motion explains) measures nothing: where the prediction
moves the point, an exact zero is no measurement.

The dense J at the point is a poor predictor on thin tools: it is learnt from the flow there,
which DIS blends with the background (a tool head's J came out at half its true size), and a
person walking behind the head writes the person's motion into it. The point's own track is
better evidence: positions the appearance anchor holds on the tool. So the tracker also learns
the point's Jacobian from its own displacements (a Kalman filter on the 2 x Nj entries with
forgetting over ``local_memory`` frames, its noise the running residual), and predicts with
both, weighted by their variances, each variance scaled up by how far the prediction's errors
on the point's track have exceeded it (the mean normalised innovation squared: the dense J's
variance comes from the estimator, which cannot know that its flow was the background's). It
learns only from frames it trusted (flow accepted, or a good key match), so a person's motion
it rejected does not teach it. The same own J is a better estimate of the point's J than the
dense one: ``jacobian`` (the wrapper's ``J_self``) can report the two fused
(``fuse_jacobian``).

A person who walks behind the tip before any J is known (while the robot explores) still takes
the point: nothing can reject the person's flow then. What is always known is where the point
was given, and at which joint angles: the camera and the body are rigid, so whenever the
joints stand still at those angles again (the sum of the measured joint motion since is
within ``home_tolerance``), the point is there again, whatever the track did in between (a
loop closure). The tracker puts it back, with the key of that first frame; the learning
servos return there after exploring for this.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from dije_gym.flow import to_grey
from dije_gym.validation import check_count, check_number


def sample(field: np.ndarray, point: np.ndarray, scale: int = 1) -> np.ndarray:
    """Bilinear sample of ``field`` (H, W, ...) at the pixel (u, v); the nearest border pixel's
    neighbourhood outside (a point may sit on or just off the border). With ``scale`` s the
    field lies on a grid s times coarser than the image the point is in (``DIJEWrapper``'s
    working resolution): its cell (i, j) covers the image pixels s i .. s i + s - 1, centred on
    s i + (s - 1) / 2. The values are returned as stored (in the grid's units), float64."""
    # numba loads on first use: the servos' module and the CLI import this one without it
    from dije_gym import _kernels

    values = _kernels.bilinear_at(_as_float(field), float(point[0]), float(point[1]), scale)
    return values.reshape(field.shape[2:])


def _as_float(field: np.ndarray) -> np.ndarray:
    """``field`` (H, W, ...) as the compiled samples take it: (H, W, K), in a float type (they
    weigh in the field's own type; an integer field goes to float64)."""
    if field.dtype.kind != "f":
        field = field.astype(np.float64)
    return field.reshape(*field.shape[:2], -1)


def _largest(values: np.ndarray) -> float:
    """max |values| of a short vector (numpy's reduction costs more than the loop)."""
    return max(map(abs, values.tolist()))


def _square(vector) -> float:
    """|vector|^2 of a 2-vector: the bits of numpy's sum of its squares, without the overhead
    of numpy's calls on so short a vector (a tracker step made about a hundred)."""
    x, y = float(vector[0]), float(vector[1])
    return x * x + y * y


def _length(vector) -> float:
    """|vector| of a 2-vector: the bits of ``np.linalg.norm``."""
    return math.sqrt(_square(vector))


def _peak(values: np.ndarray, i: int) -> float:
    """Sub-pixel offset of a maximum at ``i`` from the parabola through it and its neighbours."""
    if not 0 < i < len(values) - 1:
        return 0.0
    left, mid, right = float(values[i - 1]), float(values[i]), float(values[i + 1])
    denom = left - 2 * mid + right
    return 0.0 if denom >= 0 else 0.5 * (left - right) / denom


# Smallest share of the key a mask must keep (fewer pixels match anywhere).
KEY_MASK_SHARE = 0.2
# How far, relative to the point's displacement, a pixel's flow may differ from it and the pixel
# still count as moving with the point (for the key's mask).
MOTION_TOLERANCE = 0.5
# The loop closure's reach: the joints within HOME_TOLERANCE rad of the angles at which the
# point was given, each moving less than HOME_STILL_DQ rad a frame for HOME_STILL_FRAMES
# frames (a passive joint of a tool settles too). The reach is wide enough for the joints'
# sag under a heavy tool (the targets of the start hold the arm within a few mrad of the start
# angles); the dense J moves the point by the difference, and the home key's match then
# places it exactly (it is the tip's own appearance at nearly the same angles).
HOME_TOLERANCE = 0.01
HOME_STILL_DQ = 2e-3
HOME_STILL_FRAMES = 2
# px: a loop closure that moves the point further found it lost; what its own J learnt from
# the lost track goes.
HOME_LOST_PX = 2.0
# The point's own J's relative error beyond its variance (``local_rel_std``), half the dense
# J's 0.3. The own J is learnt from the point's own track and predicted a thin tip's 4-8 px a
# frame within 0.5 px in traced episodes, where the dense J, learnt from DIS's flow blended with
# the background, predicted half of it. With the dense J's 0.3 for both, the two weighed alike,
# the fused prediction fell 1-2 px a frame behind the tip, and the gate (3 standard deviations
# of it, about 5 px at 5 px a frame) accepted DIS's lagging flow, near 0 at the tip, until the
# key lost it. Measured on three generated families (151 first targets of 180 against 144); it
# cost Vacuum one of 10, its rolling head's motion not the joints' alone
# (docs/servo.md#tracking-p_self-dije_gymtrackingpy).
LOCAL_REL_STD = 0.15
# px a frame: the point's motion from which a frame counts towards ``unconfirmed``.
UNCONFIRMED_MOTION = 0.5


class SelfPointTracker:
    """Tracks one image point of the robot body with flow and the dense Jacobian.

    Args:
        width, height: image size, px.
        gate: innovation gate, in standard deviations of the predicted displacement.
        rel_std: relative standard deviation of the dense J's predicted displacement J dq
            beyond what its variance says (J's relative error), of the larger of the two
            predicted motions.
        local_rel_std: the same for the point's own J (``LOCAL_REL_STD``; set to ``rel_std``
            for the former tracker, one term for both).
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
        key_motion: the point's smallest displacement in a frame, px, for a new key, which
            is then masked to the pixels whose flow lies within this (or half the
            displacement, if larger) of the point's; exactly zero flow where the prediction
            moves the point this far is no measurement. 0: a new key on any frame, masked by
            the self label alone, and any flow measures (the tracker of 0.2.0).
        local_memory: frames over which the point's own Jacobian is learnt (forgetting factor
            1 - 1 / local_memory); 0 predicts with the dense J alone (the tracker of 0.2.0).
        local_prior: the variance of each entry of the point's own Jacobian before any
            motion is seen, (px/rad)^2.
        home_tolerance: the loop closure's reach, rad: where the joints stand still within
            this of the posture at which the point was given (the sum of the measured joint
            motion since), the point is put back where it was given, moved by the dense J
            for the difference, with the key of that frame (0: no loop closure).
        fuse_jacobian: ``jacobian`` reports the dense J at the point fused with the point's
            own (each column weighted by its variance, scaled as for the prediction) instead
            of the dense J alone (the paper's J_self). Off by default: three times closer to
            the true J on the generated tools, but the servo on it ran away further where
            the track was lost (docs/servo.md#tracking-p_self-dije_gymtrackingpy).

    Attributes:
        point: the tracked pixel (u, v).
        accepted: whether the last frame's flow was accepted as a measurement.
        unconfirmed: frames on which the point moved (at least ``UNCONFIRMED_MOTION`` px)
            since its key last matched well: how long it has been carried by flow and
            prediction alone. On a thin tool tip a lost track shows here first: it keeps
            moving as the joints predict, but nothing that looks like the tip is found
            under it (0 without images or with ``key_radius=0``).
        unconfirmed_rejected: of those frames, the ones whose flow was not accepted. A good
            track on a thin tip turning against a changing background can go many frames
            without a good match while its flow keeps agreeing with the joints; a track that
            slid onto the background or a person sees flow the joints do not explain.
        unmatched: frames, moving or not, since the key last matched well (0 without images
            or with ``key_radius=0``): a good track on a tool head that the floor holds
            still while the joints move keeps matching; a track stranded on the background
            does not.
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
        key_motion: float = 0.5,
        local_memory: float = 30.0,
        local_prior: float = 1e6,
        home_tolerance: float = HOME_TOLERANCE,
        fuse_jacobian: bool = False,
        local_rel_std: float = LOCAL_REL_STD,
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
        self.key_motion = check_number("key_motion", key_motion, "px", allow_low=True)
        self.local_memory = check_number("local_memory", local_memory, "frames", allow_low=True)
        if 0 < self.local_memory <= 1:
            raise ValueError(f"local_memory must be 0 (off) or above 1 frame, got {local_memory!r}")
        self.local_prior = check_number("local_prior", local_prior, "(px/rad)^2")
        self.home_tolerance = check_number("home_tolerance", home_tolerance, "rad", allow_low=True)
        self.fuse_jacobian = bool(fuse_jacobian)
        self.local_rel_std = check_number("local_rel_std", local_rel_std, "relative", allow_low=True)
        self.point = np.zeros(2)
        self.accepted = False
        self.unconfirmed = self.unconfirmed_rejected = self.unmatched = 0
        self._local: _PointJacobian | None = None
        # What ``predict`` made for the next ``update``: the joint motion and the predictions.
        self._dq: np.ndarray | None = None
        self._predictions: tuple | None = None
        self._key: np.ndarray | None = None
        self._key_mask: np.ndarray | None = None
        self._key_offset = np.zeros(2)
        self.reset(self.point)

    def reset(self, point, image: np.ndarray | None = None) -> None:
        """Start at the pixel (u, v) the user gave, in ``image`` (RGB or grey; the first key)."""
        point = np.asarray(point, np.float64)
        inside = point.shape == (2,) and bool(np.all(np.isfinite(point)))
        if not (inside and 0 <= point[0] <= self.width - 1 and 0 <= point[1] <= self.height - 1):
            raise ValueError(
                f"point must be a finite pixel (u, v) of the {self.width}x{self.height} image, got {point!r}"
            )
        self._check_image(image)
        self.point = point.copy()
        self.accepted = False
        self.unconfirmed = self.unconfirmed_rejected = self.unmatched = 0
        self._local = None  # a new point: its own J is learnt afresh
        self._key = None
        self._key_mask = None
        if image is not None and self.key_radius:
            self._take_key(to_grey(image))
        # Where the point was given: at the same joint angles it is there again, whatever the
        # track did in between (the camera and the body are rigid).
        self._home = point.copy()
        self._home_key = (self._key, self._key_mask, self._key_offset)
        self._excursion: np.ndarray | None = None  # rad: the joint motion since
        self._home_shift: np.ndarray | None = None  # px: J times it, where within reach
        self._still = 0

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, columns) of the fields J, p, flow and label: the image's over ``scale``."""
        return self.height // self.scale, self.width // self.scale

    def _check_field(self, name: str, field, trailing: tuple[int, ...]) -> None:
        expected = (*self.grid_shape, *trailing)
        if np.shape(field) != expected:
            raise ValueError(
                f"{name} must have shape {expected} (the {self.width}x{self.height} image on a grid "
                f"{self.scale} times coarser), got {np.shape(field)}"
            )

    def _check_fields(self, J, p) -> int:
        """The joint count of J (H, W, 2, Nj) and p (H, W, Nj) on the grid; ValueError else."""
        n_joints = np.shape(J)[-1] if np.ndim(J) == 4 else 0
        self._check_field("J", J, (2, n_joints))
        self._check_field("p", p, (n_joints,))
        return n_joints

    def _check_image(self, image) -> None:
        if image is not None and np.shape(image)[:2] != (self.height, self.width):
            raise ValueError(
                f"image must be the {self.width}x{self.height} camera frame (H, W) or (H, W, 3), got "
                f"shape {np.shape(image)}"
            )

    @property
    def own_jacobian(self) -> np.ndarray | None:
        """The point's own J (2, Nj) px/rad, learnt from its track (None before the first
        frame and with ``local_memory=0``)."""
        return None if self._local is None else self._local.J.copy()

    def field_at(self, field: np.ndarray, point: np.ndarray, power: int = 1) -> np.ndarray:
        """``field`` (on the ``scale`` grid) sampled at the image pixel ``point``, in image
        pixels: a quantity in px^power per unit (J and flow 1, a variance of J 2)."""
        values = sample(field, point, self.scale)
        return values if self.scale == 1 else values * float(self.scale) ** power

    def jacobian(self, J: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J (2, Nj) px/rad at the point and its column variances (Nj,) (px/rad)^2, from the
        dense J (H, W, 2, Nj) and its variance p (H, W, Nj); with ``fuse_jacobian``, fused
        with the point's own J (``fuse``)."""
        self._check_fields(J, p)
        dense, variance = self.field_at(J, self.point), self.field_at(p, self.point, 2)
        return self.fuse(dense, variance) if self.fuse_jacobian else (dense, variance)

    def fuse(self, dense: np.ndarray, variance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The dense J at the point (2, Nj) px/rad and its column variances (Nj,) (px/rad)^2
        fused with the point's own J, each column weighted by its variance scaled as for the
        prediction; as given while the point has no own J.

        The point's own J is learnt from the positions the appearance anchor holds on the
        tool; the dense J there from the flow, which DIS blends with the background around a
        thin tool (on the generated tools its error at the tip is three times the own J's)."""
        local = self._local
        if local is None:
            return dense, variance
        dense, variance = np.asarray(dense, np.float64), np.asarray(variance, np.float64)
        dense_var = variance * local.dense_excess
        local_var = np.diag(local.C) * local.local_excess
        total = dense_var + local_var
        weight = np.divide(local_var, total, out=np.ones_like(total), where=total > 0)  # the dense J's
        fused_var = np.divide(dense_var * local_var, total, out=variance.copy(), where=total > 0)
        return dense * weight + local.J * (1.0 - weight), fused_var

    def predict(self, J: np.ndarray, p: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
        """Predicted displacement (2,) px and its variance (px^2) from J (H, W, 2, Nj) and the
        estimator's variance p (H, W, Nj) of the frame before, at the current point."""
        dq = np.asarray(dq, np.float64)
        if dq.shape != (self._check_fields(J, p),) or not math.isfinite(float(dq @ dq)):
            raise ValueError(f"dq must be finite, one value per column of J ({np.shape(J)[-1]}), got {dq!r}")
        self._near_home(J, dq)
        s_pred = self.field_at(J, self.point) @ dq
        dense_var = float(self.field_at(p, self.point, 2) @ (dq * dq))
        variance = dense_var + (self.rel_std**2) * float(s_pred @ s_pred)
        if self.local_memory:
            if self._local is None or self._local.J.shape[1] != dq.size:
                self._local = _PointJacobian(
                    dq.size, self.local_prior, 1.0 - 1.0 / self.local_memory, self.obs_var
                )
            local = self._local
            s_local, var_local = local.predict(dq)
            # J's relative error, for both predictions, of the larger of the two motions (the
            # point's true motion is unknown). Each its own would make the prediction of the
            # smaller motion the surer: the dense J at a thin tip comes out at half its size,
            # and the fusion then leant on it just where the tip moved fastest, lagging the
            # tip by 2-3 px a frame until the track was lost (the own J predicted within
            # 0.5 px; docs/servo.md#tracking-p_self-dije_gymtrackingpy). The own J's share of
            # it is smaller (LOCAL_REL_STD).
            larger = max(float(s_pred @ s_pred), float(s_local @ s_local))
            variance = dense_var + self.rel_std**2 * larger
            var_local = var_local + self.local_rel_std**2 * larger
            self._predictions = (s_pred, variance, s_local, var_local)
            # Each variance scaled by how far its errors on the point's own track exceeded it
            # (the dense J's variance says nothing of the flow it was learnt from).
            variance *= local.dense_excess
            var_local *= local.local_excess
            total = variance + var_local
            if total > 0:  # the two predictions weighted by their variances
                s_pred = (var_local * s_pred + variance * s_local) / total
                variance = variance * var_local / total
            self._dq = dq
        return s_pred, variance

    def update(
        self,
        flow: np.ndarray,
        s_pred: np.ndarray,
        variance: float,
        image: np.ndarray | None = None,
        label: np.ndarray | Callable[[], np.ndarray] | None = None,
    ) -> np.ndarray:
        """Advance one frame with the measured flow (H, W, 2) px and the current camera image
        (for the appearance anchor; optional); returns the new point. ``label`` (H, W), the
        self label, or a function returning it (called only where a new key needs it),
        restricts a new key to the robot's own pixels, so that the background seen around a
        thin limb or tool does not drag the match."""
        self._check_field("flow", flow, (2,))
        self._check_image(image)
        if label is not None and not callable(label):
            self._check_field("label", label, ())
        s_pred = np.asarray(s_pred, np.float64)
        finite = s_pred.shape == (2,) and math.isfinite(float(s_pred @ s_pred) + float(variance))
        if not finite or variance < 0:
            raise ValueError(
                f"s_pred must be a finite displacement (2,) px and variance a finite px^2 >= 0 (predict's "
                f"output), got {s_pred!r} and {variance!r}"
            )
        s_obs = self._measure(flow, s_pred)
        if s_obs is not None:
            d2 = _square(s_obs - s_pred)
            if d2 > self.gate**2 * (variance + self.obs_var):  # not what the joints explain
                s_obs = None
        self.accepted = s_obs is not None
        if s_obs is None:
            s = s_pred
        else:
            s = s_pred + variance / (variance + self.obs_var) * (s_obs - s_pred)
        start = self.point
        self.point = self.point + s
        matched = False
        if image is not None and self.key_radius:
            # Flow the gate rejected may be right and J wrong (early on, or on a tool whose
            # passive joints J does not model): a good match of the key still moves the point,
            # so that a wrong prediction cannot strand it on the background. Only accepted
            # flow may take a new key.
            # A new key only where the point moved (a key that stopped matching while the point
            # stood still saw the background change behind it: a person passing, not the limb
            # turning), made of the pixels that moved with it.
            moved = _length(s) >= self.key_motion and self.key_motion > 0
            rekey = self.accepted and (moved or not self.key_motion)
            matched = self._anchor(to_grey(image), rekey, label, (flow, s) if moved else None)
            self.unmatched = 0 if matched else self.unmatched + 1
            if matched:
                self.unconfirmed = self.unconfirmed_rejected = 0
            elif _length(self.point - start) >= UNCONFIRMED_MOTION:
                self.unconfirmed += 1
                self.unconfirmed_rejected += not self.accepted
        dq, self._dq = self._dq, None
        # A still frame says nothing about J (and would shrink the residual).
        if self._local is not None and dq is not None and any(dq.tolist()) and (self.accepted or matched):
            self._local.update(dq, self.point - start, self._predictions)
        if self._home_shift is not None and self._still >= HOME_STILL_FRAMES:
            self._close_loop()
        return self.point.copy()

    def _near_home(self, J: np.ndarray, dq: np.ndarray) -> None:
        """Follow the joints' excursion from the point's home posture (for ``_close_loop``)."""
        if not self.home_tolerance:
            return
        self._excursion = dq.copy() if self._excursion is None else self._excursion + dq
        self._still = self._still + 1 if _largest(dq) < HOME_STILL_DQ else 0
        within = _largest(self._excursion) < self.home_tolerance
        self._home_shift = self.field_at(J, self._home) @ self._excursion if within else None

    def _close_loop(self) -> None:
        """Put the point back at its home, with its home key: the joints are there again."""
        point = self._home + self._home_shift
        if _length(point - self.point) > HOME_LOST_PX:
            self._local = None
        self.point = point
        self._key, self._key_mask, self._key_offset = self._home_key
        self.unconfirmed = self.unconfirmed_rejected = self.unmatched = 0

    def _window(self, grey: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The (2 half + 1)^2 patch centred on the point's pixel, and that pixel; None at the
        border."""
        c = np.rint(self.point).astype(int)
        if not (half <= c[0] < self.width - half and half <= c[1] < self.height - half):
            return None
        return grey[c[1] - half : c[1] + half + 1, c[0] - half : c[0] + half + 1], c

    def _take_key(
        self,
        grey: np.ndarray,
        label: np.ndarray | Callable[[], np.ndarray] | None = None,
        motion: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """The key patch around the point, masked to the pixels that moved with it where
        ``motion`` (the flow and the point's displacement) says which, else to the self label
        where half the key at least is self (a mask of a few pixels matches anywhere)."""
        window = self._window(grey, self.key_radius)
        self._key = None if window is None else window[0].copy()
        self._key_mask = None
        if window is None:
            return
        self._key_offset = self.point - window[1]  # where the point lies in the key, sub-pixel
        # The key's pixels on the fields' (possibly coarser) grid.
        rows, cols = (
            np.arange(c - self.key_radius, c + self.key_radius + 1) // self.scale for c in window[1][::-1]
        )
        for mask in self._key_masks(rows, cols, label, motion):
            if KEY_MASK_SHARE <= mask.mean() < 1:
                self._key_mask = mask.astype(np.uint8)
                return

    def _key_masks(self, rows, cols, label, motion):
        if motion is not None:
            flow, s = motion
            # The tool beside the point moves as the point does, give or take its rotation and
            # the flow's lag on thin parts; the background and a person do not.
            tolerance = max(self.key_motion, MOTION_TOLERANCE * _length(s))
            yield np.linalg.norm(flow[np.ix_(rows, cols)] * self.scale - s, axis=-1) <= tolerance
        if label is not None:
            mask = (label() if callable(label) else label)[np.ix_(rows, cols)] > 0
            if mask.mean() >= 0.5:
                yield mask

    def _anchor(
        self,
        grey: np.ndarray,
        rekey: bool,
        label: np.ndarray | Callable[[], np.ndarray] | None = None,
        motion: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> bool:
        """Match the key (and retake it where the appearance changed); whether it matched well."""
        if self._key is None:
            if rekey:
                self._take_key(grey, label, motion)
            return False
        window = self._window(grey, self.key_radius + self.key_search)
        if window is None:
            return False
        region, centre = window
        scores = cv2.matchTemplate(region, self._key, cv2.TM_CCOEFF_NORMED, mask=self._key_mask)
        iy, ix = divmod(int(scores.argmax()), scores.shape[1])
        score = float(scores[iy, ix]) if np.isfinite(scores[iy, ix]) else -np.inf
        if score < self.key_score and not rekey:
            return False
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
            self._take_key(grey, label, motion)
        return score >= self.key_score

    def _measure(self, flow: np.ndarray, s_pred: np.ndarray) -> np.ndarray | None:
        from dije_gym import _kernels

        x, y = self.point.tolist()
        sx, sy, finite = _kernels.flow_fixed_point(
            _as_float(flow), x, y, float(s_pred[0]), float(s_pred[1]), self.scale, self.iterations
        )
        if not finite:
            return None
        s = np.array([sx, sy])
        if self.key_motion and sx == 0 and sy == 0 and _length(s_pred) >= self.key_motion:
            # Exactly zero where the joints move the point: the flow's still test zeroed it (on
            # a thin tool tip the frames around the point can change less than DIS's blended
            # motion explains). That says nothing of the point; the prediction carries it.
            return None
        target = self.point + s
        if not (0 <= target[0] <= self.width - 1 and 0 <= target[1] <= self.height - 1):
            return None  # the point left the view: no flow measures it
        if _length(self.field_at(flow, target) - s) > self.consistency_px:
            return None
        return s


class _PointJacobian:
    """The tracked point's own Jacobian (2 x Nj), learnt from its displacements: a Kalman
    filter on J's rows (shared covariance, random-walk J by forgetting) whose measurement noise
    is the running mean of its residuals. It also keeps how well the two predictions' variances
    held on the frames learnt from: the mean of the squared error over the variance (the
    normalised innovation squared, 1 for a variance that is right)."""

    # Before any frame: the residual assumed, px^2 per axis.
    PRIOR_NOISE = 1.0

    def __init__(self, n_joints: int, prior: float, forget: float, min_var: float) -> None:
        self.J = np.zeros((2, n_joints))
        self.C = np.eye(n_joints) * prior  # (px/rad)^2
        self.forget = forget
        self.min_var = min_var
        # Running means over the memory, on the frames learnt from, of the dense and the own
        # prediction's normalised squared errors and of the own fit's residual (px^2 per
        # axis); corrected for their start at 0 as Adam's moments are.
        self._sums = np.zeros(3)
        self._weight = 0.0

    def _mean(self, i: int, default: float) -> float:
        return float(self._sums[i] / self._weight) if self._weight else default

    @property
    def dense_excess(self) -> float:
        """How many times its variance the dense prediction's squared error was (at least 1)."""
        return max(self._mean(0, 1.0), 1.0)

    @property
    def local_excess(self) -> float:
        """The same for the own prediction."""
        return max(self._mean(1, 1.0), 1.0)

    @property
    def noise(self) -> float:
        return max(self._mean(2, self.PRIOR_NOISE), self.min_var)

    def predict(self, dq: np.ndarray) -> tuple[np.ndarray, float]:
        """J dq and its variance per axis, px^2."""
        return self.J @ dq, float(dq @ self.C @ dq) / self.forget + self.noise

    def update(self, dq: np.ndarray, displacement: np.ndarray, predictions: tuple) -> None:
        """Learn from a trusted frame's joint motion and displacement, given the two
        predictions made for it (dense, its variance, own, its variance)."""
        dense, dense_var, local, local_var = predictions
        nis = [
            0.5 * _square(displacement - x) / v if v > 0 else 1.0
            for x, v in ((dense, dense_var), (local, local_var))
        ]
        C = self.C / self.forget
        Cx = C @ dq
        gain = Cx / (float(dq @ Cx) + self.noise)
        self.J += (displacement - self.J @ dq)[:, None] * gain  # np.outer's product, without its call
        self.C = C - gain[:, None] * Cx
        residual = displacement - self.J @ dq
        rate = 1.0 - self.forget
        self._sums += rate * (np.array([*nis, 0.5 * float(residual @ residual)]) - self._sums)
        self._weight += rate * (1.0 - self._weight)
