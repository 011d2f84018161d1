"""``DenseJacobianEstimator``: the image Jacobian of every pixel (the paper's section III).

Arrays in, arrays out: no MuJoCo, no env, so it runs on a real robot's camera as well.
Per pixel i, a simplified Kalman filter whose state is the 2 x Nj image Jacobian J_i and
whose covariance is diagonal with one variance per joint shared by the u and v rows (the
vector p_i). Each frame: transport J (and p) to where the content moved (``transport``),
predict p += q, update with the measured flow u_i and the measured joint displacement dq:

    J_i <- J_i + (u_i - J_i dq)(p_i * dq)^T / (p_i^T dq^2 + r)
    p_i <- p_i * (1 - p_i * dq^2 / (p_i^T dq^2 + r)),   p_i <= p_max

(``covariance="full"``, an option: each pixel's full Nj x Nj covariance instead, the gain
along P_i dq; ``estimator_reference`` has its equations.)

Beyond the paper, ``evidence`` (H, W) px^2 records per pixel how much of the motion its J
predicted the flow confirmed: each frame it gains |J_{k|k-1} dq|^2 - |u - J_{k|k-1} dq|^2 /
``evidence_ratio`` (clipped to +-``evidence_max``) and travels with J. The arm's pixels, whose J
predicts their motion, gather it; a person's (motion J does not predict) and background that
inherited a J (a ghost, which predicts motion that does not happen) lose it; a still pixel keeps
what it had, so the label outlasts a pause. With ``evidence_decay`` every pixel's record also
loses that much a frame while the joints move: the arm's moving pixels win it back, a ghost whose
J the current motion does not excite (the arm's J left on the floor where it held after a reach)
does not. ``SelfRecognizer(evaluation="evidence")`` judges clusters by it.

Units (docs/conventions.md): J px/rad; dq rad/frame; flow px/frame; so p, q, p0 and p_max are
(px/rad)^2 and r is px^2. The paper's p0 = 1 presumes units it does not state: with |J| of
100-1000 px/rad here it would take hundreds of frames to grow; defaults are measured
(docs/estimator_history.md: q = 100 follows J as the babbling arm changes configuration better
than q = 10).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dije_gym import _kernels
from dije_gym.validation import check_count, check_number, is_int

TRANSPORTS = ("hybrid", "fixed_point", "predicted", "observed", "none")
ENTERING = ("keep", "prior")
COVARIANCES = ("diagonal", "full")
_MODES = {
    "none": _kernels.NONE,
    "observed": _kernels.OBSERVED,
    "predicted": _kernels.PREDICTED,
    "fixed_point": _kernels.FIXED_POINT,
    "hybrid": _kernels.HYBRID,
}
MAX_PIXELS = 4096 * 4096
# No joint turns 10 rad in a frame (300 rad/s at 30 fps): such a dq is a unit or sensor error.
MAX_DQ = 10.0
# Joint motion, rad/frame, from which a frame takes the record's full decay (``evidence_decay``):
# a settling arm (|dq| ~ 1e-5) decays nothing, so the label outlasts a pause however long.
DECAY_DQ = 1e-3
# With ``carry_deficit=False``: a pixel's content is new where its flow differs from its last
# frame's by more than this share of itself (background the leading edge covers moved less or
# not at all; a limb's own inside moves as it did).
CHANGED_SHARE = 0.5


class DenseJacobianEstimator:
    """Dense image Jacobian estimator (DIJE).

    Args:
        height, width: image size in pixels.
        n_joints: Nj, the number of joints whose displacement ``dq`` is given each step.
        transport: how J follows the image content between frames:
            ``"hybrid"`` (default) takes, per pixel, the source among the fixed-point shift,
            the observed flow and the predicted flow that best solves the backward warp
            (|P(x - s) - s|, P = J dq) and best predicts the observed flow (|P(x - s) - u|):
            the fixed point inside a limb, the observed flow where a limb's leading edge
            covers background (the fixed point finds the background's J there), the predicted
            flow where its trailing edge uncovers background (the fixed point lands back on
            the limb and leaves a ghost of its J), never the observed flow of motion J does
            not predict (which is how the paper's eq. 9 leaks);
            ``"fixed_point"`` samples J at x - s with s <- (J dq)(x - s) iterated
            ``fixed_point_iterations`` times from the predicted flow: the backward warp of the
            predicted flow, which moves a limb's J with the limb even when it moves much of its
            width in a frame. It converges where the predicted flow varies by less than a pixel
            per pixel (inside a rigidly moving limb); elsewhere (limb edges, noise) it stops at
            the iteration count and the result is sensitive to rounding;
            ``"predicted"`` the paper's eq. (10), x - J(x) dq, with the destination
            pixel's own J; ``"observed"`` the paper's naive eq. (9) with the measured flow
            (it lets J leak onto moving background: kept to reproduce that); ``"none"``.
        q: process noise variance per frame, (px/rad)^2.
        r: observation noise variance of the flow, px^2.
        p0: initial variance, (px/rad)^2; also the variance of content entering the view with
            ``entering="prior"``.
        p_max: upper bound of p, (px/rad)^2: p grows by q every still frame.
        transport_p: move p with J (True) or leave it in place; measured on Reach
            (docs/estimator_history.md), the J error is the same either way and labels differ
            within the seed spread.
        fixed_point_iterations: iterations of the fixed-point (and hybrid) transport. One (the
            default) measured as accurate as three on Reach and two worse
            (docs/estimator_history.md): at limb edges, where the iteration does not contract,
            s alternates and even counts fall back towards the paper's predicted transport.

        evidence_ratio: share of the predicted motion energy the innovation may take before a
            frame counts against a pixel's evidence.
        evidence_max: bound of |evidence|, px^2: how long a record outweighs new frames.
        evidence_decay: evidence every pixel loses a frame while the joints move (``decay_for``),
            px^2: a record must then be renewed by motion J predicts, not only never
            contradicted. It removes the ghosts a servo's hold leaves, and costs the arm's
            label over long holds, so it is off by default (docs/estimator.md#ghosts-at-a-hold;
            0.2 at 320 px wide was measured there; scale it with the width squared).
        entering: content that enters the view, where the transport's source lies outside the
            image. ``"keep"`` (default): a pixel whose predicted source x - J(x) dq lies outside
            keeps its J, p and evidence, as for invalid flow (the exact flow marks those pixels
            invalid): the arm entering across the image's edge is the arm the pixel showed.
            ``"prior"``: the transport samples outside, where J reads 0, p reads p0 and the
            evidence 0 (the paper's equations as written, the only rule up to version 0.2.0):
            the arm entered with J = 0 and negative evidence, so a band of the arm along the
            edge, as wide as its motion a frame, lost its label and learned J anew
            (docs/estimator.md#the-arm-entering-the-view).
        min_dq: joint motion |dq| (rad/frame) below which a frame teaches J nothing (it is
            treated as dq = 0: J is carried, p grows, evidence judges the flow as unexplained).
        refuted_evidence: px^2; where > 0, a pixel whose record is at most -refuted_evidence
            gains only what J predicts of the change of its flow since the last frame,
            min(|J dq|^2, |J dq - u_prev|^2), instead of |J dq|^2. While dq keeps its direction
            anything moving steadily (a walking person) is predicted once J fits it, and would
            gain a record like the arm's; J foresees a change of the flow only on the robot.
            Off (0) by default (docs/estimator.md#off-this-protocol; 10 measured there).
        contradicted_evidence: px^2; where > 0, the record of a pixel whose flow goes against the
            motion its J predicts (u . J dq < 0, |J dq|^2 >= contradicted_motion) may fall to
            -contradicted_evidence instead of -evidence_max, and other losses do not push a
            record below -evidence_max further. The record regains at the rate of the motion J
            predicts, so a pixel contradicted once stays unlabelled for a while: a person whose
            steady walk J fitted while dq kept one direction is contradicted when dq turns,
            and fits again within frames. 300 (about a second of a walk at 3 px a frame);
            0 restores the earlier rule, up to rounding
            (docs/estimator.md#a-person-that-j-fits-while-dq-keeps-its-direction).
        contradicted_motion: px^2 per frame^2, the least predicted motion |J dq|^2 whose
            reversal contradicts J: a J that predicts next to nothing is not contradicted,
            since a still pixel's flow noise goes against it half the time.
        carry_deficit: with the hybrid transport, whether content the observed flow carries (a
            limb's leading edge covering background) brings its source's deficit, a record
            between -``evidence_max`` and 0. The source there is the strip the edge covered a
            frame before, whose record fell because its J was then the background's; the J it
            carries now was corrected since, and the observed flow traces it only where it
            predicts this frame's motion. While the arm moves fast the strip wins its record
            back within a frame; as it slows down, the gain |J dq|^2 shrinks and the last strips
            stop unlabelled. ``False`` carries such a record as 0 where the content is new at
            the pixel (its flow differs from the pixel's last by more than ``CHANGED_SHARE`` of
            itself: a moving body's inside, whose flow J may fit loosely, keeps its record); a
            contradicted record (below -``evidence_max``) keeps its depth either way.
            ``False`` is the default; ``True``, the earlier default, lets the last strips a
            slowing arm covers stop unlabelled (docs/estimator.md#the-last-strips-a-slowing-arm-covers).
        covariance: ``"diagonal"`` (the paper's simplified filter): one variance per joint,
            the gain along p * dq. ``"full"``: each pixel's Nj x Nj covariance P (recursive
            least squares per pixel), transported as p is, P += q I a frame, the gain along
            P dq, P -= (P dq)(P dq)^T / (dq^T P dq + r), and P scaled as D P D (D diagonal,
            at most 1) to keep its diagonal at most p_max. The diagonal filter gains along
            every joint that moved, so once the joints have all moved it corrects J along the
            whole dq, and what it learnt along the directions dq took before is lost. P knows
            which directions of J it has learnt, and corrects J in the new directions only
            (docs/estimator.md#which-directions-j-has-learnt). ``p`` is then P's diagonal.

    Attributes ``J`` (H, W, 2, Nj), ``p`` (H, W, Nj) and ``evidence`` (H, W) are the live
    float32 state, assignable in place (warm starts, tests); with ``covariance="full"`` the
    state is ``P`` (H, W, Nj, Nj) and ``p`` its diagonal, written by each step. ``innovation``
    (H, W, 2) px is the last step's flow that the transported J did not predict, u - J_{k|k-1}
    dq (0 where the flow was invalid): the evidence ``MotionGate`` uses to tell the robot from
    other moving things. ``step`` double-buffers: after a step they are other arrays, so read
    ``est.J`` (or the return value) anew rather than keeping an old one.
    """

    def __init__(
        self,
        height: int,
        width: int,
        n_joints: int,
        transport: str = "hybrid",
        q: float = 100.0,
        r: float = 0.25,
        p0: float = 1e4,
        p_max: float = 1e5,
        transport_p: bool = True,
        fixed_point_iterations: int = 1,
        evidence_ratio: float = 0.25,
        evidence_max: float = 30.0,
        min_dq: float = 0.0,
        evidence_decay: float = 0.0,
        entering: str = "keep",
        refuted_evidence: float = 0.0,
        contradicted_evidence: float = 300.0,
        contradicted_motion: float = 1.0,
        carry_deficit: bool = False,
        covariance: str = "diagonal",
    ) -> None:
        check_count("height", height, "pixels")
        check_count("width", width, "pixels")
        check_count("n_joints", n_joints, "joints")
        if height * width > MAX_PIXELS:
            raise ValueError(f"{height}x{width} exceeds the {MAX_PIXELS} pixels the estimator allows")
        if transport not in _MODES:
            raise ValueError(f"unknown transport {transport!r}; valid: {', '.join(TRANSPORTS)}")
        if entering not in ENTERING:
            raise ValueError(f"unknown entering {entering!r}; valid: {', '.join(ENTERING)}")
        if covariance not in COVARIANCES:
            raise ValueError(f"unknown covariance {covariance!r}; valid: {', '.join(COVARIANCES)}")
        self.covariance = covariance
        check_count("fixed_point_iterations", fixed_point_iterations, "iterations")
        self.height, self.width, self.n_joints = int(height), int(width), int(n_joints)
        self.transport = transport
        self.entering = entering
        self.q = check_number("q", q, "(px/rad)^2 per frame", allow_low=True)
        self.r = check_number("r", r, "px^2")
        self.p0 = check_number("p0", p0, "(px/rad)^2")
        self.p_max = check_number("p_max", p_max, "(px/rad)^2")
        if self.p_max < self.p0:
            raise ValueError(f"p_max ({p_max}) must be >= p0 ({p0})")
        self.transport_p = bool(transport_p)
        self.fixed_point_iterations = int(fixed_point_iterations)
        self.evidence_ratio = check_number("evidence_ratio", evidence_ratio, "share of the motion energy")
        self.evidence_max = check_number("evidence_max", evidence_max, "px^2")
        self.evidence_decay = check_number("evidence_decay", evidence_decay, "px^2 per frame", allow_low=True)
        self.min_dq = check_number("min_dq", min_dq, "rad/frame", allow_low=True)
        self.refuted_evidence = check_number("refuted_evidence", refuted_evidence, "px^2", allow_low=True)
        self.contradicted_evidence = check_number(
            "contradicted_evidence", contradicted_evidence, "px^2", allow_low=True
        )
        self.contradicted_motion = check_number("contradicted_motion", contradicted_motion, "px^2")
        self.carry_deficit = bool(carry_deficit)
        if 0 < self.contradicted_evidence < self.evidence_max:
            raise ValueError(
                f"contradicted_evidence ({contradicted_evidence}) must be 0 (off) or at least "
                f"evidence_max ({evidence_max}): it is how far below the usual bound a record may fall"
            )
        # A point cannot move further than the image diagonal in a frame and stay in view.
        self.max_flow = float(np.hypot(height, width))
        shape = (self.height, self.width)
        self.J = np.zeros(shape + (2, self.n_joints), np.float32)
        self.p = np.full(shape + (self.n_joints,), self.p0, np.float32)
        self._J_next = np.empty_like(self.J)
        self._p_next = np.empty_like(self.p)
        # The full covariance (``covariance="full"``), None with the diagonal one.
        self.P = self._P_next = None
        if covariance == "full":
            self.P = np.zeros(shape + (self.n_joints, self.n_joints), np.float32)
            self._P_next = np.empty_like(self.P)
        # Zero-padded predicted flow of the fixed-point transport (the kernel writes the interior).
        pad = 2 * _kernels.PAD
        self._pred = np.zeros((self.height + pad) * (self.width + pad) * 2, np.float32)
        self.innovation = np.zeros(shape + (2,), np.float32)
        self.evidence = np.zeros(shape, np.float32)
        self._evidence_next = np.empty_like(self.evidence)
        # The last step's flow (0 where it had none), for ``refuted_evidence`` and ``carry_deficit``.
        self.flow_prev = np.zeros(shape + (2,), np.float32)
        self._flow_next = np.zeros_like(self.flow_prev)  # the step's usable flow, then flow_prev
        self._new = np.zeros(shape, np.uint8)  # where the content is new (carry_deficit=False)
        self.reset()

    def reset(self) -> None:
        """Forget everything: J = 0, p = p0."""
        self.J[...] = 0.0
        self.p[...] = self.p0
        if self.P is not None:
            self.P[...] = np.eye(self.n_joints, dtype=np.float32) * np.float32(self.p0)
        self.innovation[...] = 0.0
        self.evidence[...] = 0.0
        self.flow_prev[...] = 0.0
        self.frames = 0

    def _check(self, flow: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        flow = np.asarray(flow)
        if flow.shape != (self.height, self.width, 2):
            raise ValueError(f"flow must have shape {(self.height, self.width, 2)}, got {flow.shape}")
        if not np.issubdtype(flow.dtype, np.floating):
            raise ValueError(f"flow must be a float array (px/frame), got dtype {flow.dtype}")
        return np.ascontiguousarray(flow, dtype=np.float32), self._check_dq(dq)

    def _check_dq(self, dq: np.ndarray) -> np.ndarray:
        """dq as float32 (Nj,): real, finite and within MAX_DQ; ValueError otherwise."""
        dq = np.asarray(dq)
        if dq.shape != (self.n_joints,):
            raise ValueError(f"dq must have shape ({self.n_joints},), got {dq.shape}")
        if not np.issubdtype(dq.dtype, np.floating) and not np.issubdtype(dq.dtype, np.integer):
            raise ValueError(f"dq must be a real array (rad/frame), got dtype {dq.dtype}")
        if not np.all(np.isfinite(dq)) or np.abs(dq).max(initial=0) > MAX_DQ:
            raise ValueError(f"dq must be finite and within +-{MAX_DQ} rad/frame, got {dq}")
        return np.ascontiguousarray(dq, dtype=np.float32)

    def step(self, flow: np.ndarray, dq: np.ndarray, unsourced: np.ndarray | None = None) -> np.ndarray:
        """Advance one frame with the measured flow (H, W, 2) px and joint displacement dq (Nj,)
        rad; return J (the live array). Pixels whose flow is not finite, or has a component
        longer than the image diagonal, keep their J and p. ``unsourced`` (H, W) bool, the flow
        backend's source test (``OpenCVFlow.unsourced``): pixels whose flow comes from content
        that stayed where it was end the step with a record of at most 0, whatever their J
        carried there (the wake DIS's flow draws behind a limb, docs/estimator.md#the-wake-behind-a-limb)."""
        flow, dq = self._check(flow, dq)
        if unsourced is not None:
            unsourced = np.asarray(unsourced)
            if unsourced.shape != (self.height, self.width) or unsourced.dtype != bool:
                raise ValueError(
                    f"unsourced must be a bool mask of shape {(self.height, self.width)}, "
                    f"got {unsourced.dtype} of shape {unsourced.shape}"
                )
        if float(np.dot(dq, dq)) < self.min_dq**2:
            # Too little joint motion to learn J from: the flow is then all other things' motion
            # (a person), which would teach J u dq^T / |dq|^2, unbounded as dq -> 0.
            dq = np.zeros_like(dq)
        mode = _MODES[self.transport]
        # the flow as the next step's flow_prev, where a rule needs it, and where the content is
        # new at a pixel (carry_deficit=False): one compiled pass
        keeps_flow = bool(self.refuted_evidence) or not self.carry_deficit
        if keeps_flow:
            _kernels.usable_flow(
                flow.reshape(-1),
                np.float32(self.max_flow),
                self.flow_prev.reshape(-1),
                np.float32(CHANGED_SHARE**2),
                self._flow_next.reshape(-1),
                None if self.carry_deficit else self._new.reshape(-1),
            )
        dq_joints = tuple(np.float32(x) for x in dq)
        J = self.J.reshape(-1)
        if mode in (_kernels.FIXED_POINT, _kernels.HYBRID):
            _kernels.call(_kernels.padded_predicted_flow, self.n_joints, J, dq_joints, self.width, self._pred)
        _kernels.call(
            _kernels.step,
            self.n_joints,
            J,
            self.p.reshape(-1),
            flow.reshape(-1),
            dq_joints,
            self._pred,
            self.width,
            mode,
            self.fixed_point_iterations,
            np.float32(self.q),
            np.float32(self.r),
            np.float32(self.p0),
            np.float32(self.p_max),
            np.float32(self.max_flow),
            self.transport_p,
            self._J_next.reshape(-1),
            self._p_next.reshape(-1),
            self.innovation.reshape(-1),
            self.evidence.reshape(-1),
            self._evidence_next.reshape(-1),
            np.float32(self.evidence_ratio),
            np.float32(self.evidence_max),
            np.float32(self.decay_for(dq)),
            self.entering == "keep" and mode != _kernels.NONE,
            self.flow_prev.reshape(-1) if self.refuted_evidence else None,
            np.float32(self.refuted_evidence),
            np.float32(self.contradicted_evidence),
            np.float32(self.contradicted_motion),
            None if self.carry_deficit else self._new.reshape(-1),
            None if self.P is None else self.P.reshape(-1),
            None if self.P is None else self._P_next.reshape(-1),
        )
        if keeps_flow:
            self.flow_prev, self._flow_next = self._flow_next, self.flow_prev
        # Double buffering: the arrays swap roles each step (no copy); est.J is the new one.
        self.J, self._J_next = self._J_next, self.J
        self.p, self._p_next = self._p_next, self.p
        if self.P is not None:
            self.P, self._P_next = self._P_next, self.P
        self.evidence, self._evidence_next = self._evidence_next, self.evidence
        if unsourced is not None:
            np.minimum(self.evidence, np.float32(0.0), out=self.evidence, where=unsourced)
        self.frames += 1
        return self.J

    @property
    def lowest_record(self) -> float:
        """The lowest evidence a pixel can hold, px^2: -evidence_max, or -contradicted_evidence
        where that is lower."""
        return -max(self.evidence_max, self.contradicted_evidence)

    def decay_for(self, dq: np.ndarray) -> float:
        """The evidence every pixel loses this frame: ``evidence_decay`` once the joints move by
        ``DECAY_DQ`` rad/frame or more, less in proportion to |dq|^2 below that."""
        return self.evidence_decay * min(1.0, float(np.dot(dq, dq)) / DECAY_DQ**2)

    def predict_flow(self, dq: np.ndarray) -> np.ndarray:
        """The flow J dq (H, W, 2) px that the current estimate expects for dq."""
        dq = self._check_dq(dq)
        out = np.empty((self.height, self.width, 2), np.float32)
        dq_joints = tuple(np.float32(x) for x in dq)
        _kernels.call(_kernels.predicted_flow, self.n_joints, self.J.reshape(-1), dq_joints, out.reshape(-1))
        return out

    # -- state -----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Copies of the state (``np.savez(path, **est.state_dict())`` saves it)."""
        state = {
            "J": self.J.copy(),
            "p": self.p.copy(),
            "evidence": self.evidence.copy(),
            "flow_prev": self.flow_prev.copy(),
            "frames": np.int64(self.frames),
        }
        if self.P is not None:
            state["P"] = self.P.copy()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()`` output (or an ``np.load`` of it); shapes must match. A state
        without ``evidence`` or ``flow_prev`` (saved before they existed) starts with none; with
        ``covariance="full"``, one without ``P`` (a diagonal filter's) starts from P = diag(p)."""
        # As the estimator holds them (float32, where 1e39 is inf), all checked before any is set.
        with np.errstate(over="ignore"):  # an overflow is an inf, which the checks below reject
            J, p = np.asarray(state["J"], np.float32), np.asarray(state["p"], np.float32)
            evidence = np.asarray(state.get("evidence", np.zeros(self.evidence.shape)), np.float32)
            flow_prev = np.asarray(state.get("flow_prev", np.zeros(self.flow_prev.shape)), np.float32)
            P = None if self.P is None else state.get("P")
            if self.P is not None:
                eye = np.eye(self.n_joints, dtype=np.float32)
                P = p[..., :, None] * eye if P is None else np.asarray(P, np.float32)
        frames = state.get("frames", 0)
        if isinstance(frames, np.ndarray) and frames.shape == ():  # as np.load gives it
            frames = frames.item()
        if not is_int(frames) or frames < 0:
            raise ValueError(f"frames must be an int >= 0, got {frames!r}")
        if J.shape != self.J.shape or p.shape != self.p.shape:
            raise ValueError(
                f"state of shapes J {J.shape}, p {p.shape} does not fit this estimator "
                f"(J {self.J.shape}, p {self.p.shape})"
            )
        if not (np.all(np.isfinite(J)) and np.all(np.isfinite(p))) or p.min() < 0 or p.max() > self.p_max:
            raise ValueError(f"state must be finite with 0 <= p <= p_max ({self.p_max})")
        if evidence.shape != self.evidence.shape or not np.all(np.isfinite(evidence)):
            raise ValueError(f"evidence must be finite of shape {self.evidence.shape}, got {evidence.shape}")
        if flow_prev.shape != self.flow_prev.shape or not np.all(np.isfinite(flow_prev)):
            raise ValueError(
                f"flow_prev must be finite of shape {self.flow_prev.shape}, got {flow_prev.shape}"
            )
        if P is not None and (P.shape != self.P.shape or not np.all(np.isfinite(P))):
            raise ValueError(f"P must be finite of shape {self.P.shape}, got shape {P.shape}")
        self.J[...] = J
        self.p[...] = p
        if P is not None:
            self.P[...] = P
        self.evidence[...] = np.clip(evidence, self.lowest_record, self.evidence_max)
        self.flow_prev[...] = flow_prev
        self.frames = int(frames)
