"""The DIJE estimator written straight from the paper's equations, in plain numpy (float64).

Slow and kept for tests: ``DenseJacobianEstimator`` (the fast one) must match it. Section
III of the paper, per pixel i, with flow u_k, joint displacement dq and the state J, p:

- transport:   J_{k|k-1,i} = interp(J_{k-1}, x_i - s_i), with s_i by mode (see ``sources``)
- prediction:  p_{k|k-1} = p_{k-1} + q 1            (p transported with J when asked)
- update:      J_k = J_{k|k-1} + (u_k - J_{k|k-1} dq)(p_{k|k-1} * dq)^T / (p_{k|k-1}^T dq^2 + r)
               p_k = p_{k|k-1} * (1 - p_{k|k-1} * dq^2 / (r + p_{k|k-1}^T dq^2)),  p_k <= p_max

With a full covariance P (Nj x Nj a pixel, ``covariance="full"``), g = P_{k|k-1} dq with
P_{k|k-1} = P_{k-1} + q I:

- update:      M = P_{k|k-1} - g g^T / (dq^T g + r)
               J_k = J_{k|k-1} + (u_k - J_{k|k-1} dq) g^T / (dq^T g + r)
               P_k = D M D,  D diagonal, D_jj = min(1, sqrt(p_max / M_jj))

Interpolation is bilinear; outside the image J reads 0 and p reads p0 (the prior of content
that enters the view). Pixels whose flow is not finite, or longer than ``max_flow``, keep their
J and p, and so do, with ``keep_entering``, pixels whose predicted source x - J(x) dq lies
outside the image (content entering the view).
"""

from __future__ import annotations

import numpy as np


def bilinear(field: np.ndarray, x: np.ndarray, y: np.ndarray, outside: float) -> np.ndarray:
    """Sample ``field`` (H, W, ...) at float pixel coordinates (x column, y row)."""
    height, width = field.shape[:2]
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    out = np.zeros(x.shape + field.shape[2:])
    for dy, dx, weight in (
        (0, 0, (1 - fx) * (1 - fy)),
        (0, 1, fx * (1 - fy)),
        (1, 0, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)
        values = np.where(
            inside.reshape(inside.shape + (1,) * (field.ndim - 2)),
            field[np.clip(yi, 0, height - 1), np.clip(xi, 0, width - 1)],
            outside,
        )
        out += weight.reshape(weight.shape + (1,) * (field.ndim - 2)) * values
    return out


TRACE_PX, TRACE_REL = 1.0, 0.25  # as _kernels: a source traces the content (see ``sources``)


def nearest_sample(field: np.ndarray, x: np.ndarray, y: np.ndarray, outside: float) -> np.ndarray:
    """``field`` (H, W) at the pixel a bilinear sample at (x, y) weighs most (ties: top, left)."""
    height, width = field.shape
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    xi = x0 + (x - x0 > 0.5)
    yi = y0 + (y - y0 > 0.5)
    inside = (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)
    return np.where(inside, field[np.clip(yi, 0, height - 1), np.clip(xi, 0, width - 1)], outside)


def _hybrid_choice(predicted, fixed, flow, valid, x, y):
    """The hybrid source shift, the mask of untraced pixels and that of those whose source is
    the observed flow (see ``sources``)."""

    def judge(shift, use_flow):
        at = bilinear(predicted, x - shift[..., 0], y - shift[..., 1], 0.0)
        residual = np.sum((at - shift) ** 2, axis=-1)
        traced = residual <= TRACE_PX**2 + TRACE_REL**2 * np.sum(shift**2, axis=-1)
        mismatch = np.where(use_flow, np.sum((at - flow) ** 2, axis=-1), 0.0)
        return np.where(traced, mismatch, np.inf)

    score_c, score_a = judge(predicted, valid), judge(fixed, valid)
    score_b = np.where(valid, judge(flow, True), np.inf)
    take_a = np.isfinite(score_a) & (score_a <= score_c)
    best = np.where(take_a, score_a, score_c)
    take_b = np.isfinite(score_b) & ((score_b < best) | ((score_b == best) & ~take_a))
    shift = np.where(take_a[..., None], fixed, predicted)
    shift = np.where(take_b[..., None], flow, shift)
    untraced = ~np.isfinite(np.minimum(best, score_b))
    return shift, untraced, take_b


def sources(
    J: np.ndarray,
    flow: np.ndarray,
    dq: np.ndarray,
    transport: str,
    iterations: int,
    valid: np.ndarray | None = None,
):
    """Where each pixel's content was a frame ago, (x, y) arrays, for each transport mode:

    - ``observed``: x - u (the paper's naive update, eq. 9)
    - ``predicted``: x - J_{k-1}(x) dq (the paper's update, eq. 10)
    - ``fixed_point``: s <- interp(J_{k-1} dq, x - s), started from the predicted flow
    - ``hybrid``: of the fixed-point shift A, the observed flow B and the predicted flow C
      (P = J_{k-1} dq), those that trace the content, |P(x - s) - s|^2 <= TRACE_PX^2 +
      (TRACE_REL |s|)^2; of them the one of least |P(x - s) - u|^2 (0 where u is not valid;
      ties: A, then B); C where none traces (then also returned: the untraced mask)

    Returns (x, y) and, for ``hybrid``, the untraced mask and the mask of pixels whose source
    is the observed flow (None otherwise).
    """
    height, width = J.shape[:2]
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    valid = np.ones((height, width), bool) if valid is None else valid
    untraced = observed = None
    predicted = J @ dq  # (H, W, 2) px
    if transport == "observed":
        shift = flow
    elif transport == "predicted":
        shift = predicted
    elif transport in ("fixed_point", "hybrid"):
        shift = predicted
        for _ in range(iterations):
            shift = bilinear(predicted, x - shift[..., 0], y - shift[..., 1], 0.0)
        if transport == "hybrid":
            shift, untraced, observed = _hybrid_choice(predicted, shift, flow, valid, x, y)
    else:
        raise ValueError(f"no source for transport {transport!r}")
    return x - shift[..., 0], y - shift[..., 1], untraced, observed


def reference_step(
    J: np.ndarray,
    p: np.ndarray,
    flow: np.ndarray,
    dq: np.ndarray,
    transport: str,
    q: float,
    r: float,
    p0: float,
    p_max: float,
    transport_p: bool,
    iterations: int = 1,
    max_flow: float = np.inf,
    evidence: np.ndarray | None = None,
    evidence_ratio: float = 0.25,
    evidence_max: float = 30.0,
    evidence_decay: float = 0.0,
    keep_entering: bool = False,
    flow_prev: np.ndarray | None = None,
    refuted: float = 0.0,
    unsourced: np.ndarray | None = None,
    contradicted: float = 0.0,
    contradicted_motion: float = 1.0,
    forgiven: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One estimator step; returns the new (J, p) (p (H, W, Nj) variances, or (H, W, Nj, Nj)
    full covariances), the innovation u - J_{k|k-1} dq (0 where
    the flow is invalid) and the new evidence, in float64. Evidence (0 when not given) is
    transported from the same source as J, from the nearest pixel (0 outside the image), and
    gains |J_{k|k-1} dq|^2 - |innovation|^2 /
    evidence_ratio - evidence_decay (this frame's), clipped to +-evidence_max; with ``refuted``
    > 0, where the transported record is at most -``refuted``, the gain is at most
    |J_{k|k-1} dq - flow_prev|^2 (``flow_prev``: the last frame's flow at the pixel; None:
    zeros); where ``unsourced`` (H, W) bool is set, the new evidence is at most 0. With
    ``contradicted`` > 0 the lower bound is -``contradicted`` where the flow goes against the
    predicted motion (u . J dq < 0, |J dq|^2 >= ``contradicted_motion``), else -evidence_max or
    the transported record, whichever is lower. With ``forgiven`` (H, W) bool (hybrid), a
    record the observed flow carried to a pixel it marks, in [-evidence_max, 0), is carried as
    0."""
    J = J.astype(np.float64)
    p = p.astype(np.float64)
    flow = flow.astype(np.float64)
    dq = np.asarray(dq, np.float64)
    finite = np.all(np.abs(flow) <= max_flow, axis=-1)  # False for NaN too
    flow_safe = np.where(finite[..., None], flow, 0.0)
    evidence = np.zeros(J.shape[:2]) if evidence is None else evidence.astype(np.float64)
    if transport == "none":
        J_pred, p_pred, e_pred = J, p, evidence
    else:
        sx, sy, untraced, observed = sources(J, flow_safe, dq, transport, iterations, finite)
        J_pred = bilinear(J, sx, sy, 0.0)
        if p.ndim == 4:  # full: outside the image P reads p0 I
            eye = p0 * np.eye(p.shape[-1])
            p_pred = bilinear(p - eye, sx, sy, 0.0) + eye if transport_p else p
        else:
            p_pred = bilinear(p, sx, sy, p0) if transport_p else p
        e_pred = nearest_sample(evidence, sx, sy, 0.0)
        if untraced is not None:  # uncovered content has no record of its own yet
            e_pred = np.where(untraced, np.minimum(e_pred, 0.0), e_pred)
        if observed is not None and forgiven is not None:
            forgive = observed & forgiven & (e_pred < 0) & (e_pred >= -evidence_max)
            e_pred = np.where(forgive, 0.0, e_pred)
    innovation = flow_safe - J_pred @ dq  # (H, W, 2)
    if p.ndim == 4:
        p_pred = p_pred + q * np.eye(p.shape[-1])
        g = p_pred @ dq  # (H, W, Nj)
        denom = g @ dq + r
        gain = g / denom[..., None]
        p_new = p_pred - g[..., :, None] * g[..., None, :] / denom[..., None, None]
        diagonal = np.diagonal(p_new, axis1=-2, axis2=-1)
        D = np.sqrt(np.minimum(1.0, p_max / diagonal))
        p_new = p_new * D[..., :, None] * D[..., None, :]
    else:
        p_pred = p_pred + q
        denom = p_pred @ (dq * dq) + r  # (H, W)
        gain = p_pred * dq / denom[..., None]  # (H, W, Nj)
        p_new = np.minimum(p_pred * (1 - p_pred * dq * dq / denom[..., None]), p_max)
    J_new = J_pred + innovation[..., :, None] * gain[..., None, :]
    explained = np.sum((flow_safe - innovation) ** 2, axis=-1)
    if refuted > 0:
        prev = 0.0 if flow_prev is None else flow_prev
        changed = np.sum((flow_safe - innovation - prev) ** 2, axis=-1)
        explained = np.where(e_pred <= -refuted, np.minimum(explained, changed), explained)
    e_new = e_pred + explained - np.sum(innovation**2, axis=-1) / evidence_ratio - evidence_decay
    floor = np.full(e_new.shape, -evidence_max)
    if contradicted > 0:
        predicted = flow_safe - innovation
        against = (np.sum(flow_safe * predicted, axis=-1) < 0) & (
            np.sum(predicted**2, axis=-1) >= contradicted_motion
        )
        floor = np.where(against, -contradicted, np.minimum(floor, e_pred))
    e_new = np.clip(e_new, floor, evidence_max)
    update = finite
    if keep_entering and transport != "none":
        height, width = J.shape[:2]
        y, x = np.mgrid[0:height, 0:width].astype(np.float64)
        predicted = J @ dq
        sx, sy = x - predicted[..., 0], y - predicted[..., 1]
        update = finite & (sx >= 0) & (sx <= width - 1) & (sy >= 0) & (sy <= height - 1)
    J_new = np.where(update[..., None, None], J_new, J)
    p_new = np.where(update.reshape(update.shape + (1,) * (p.ndim - 2)), p_new, p)
    e_new = np.where(update, e_new, evidence)
    if unsourced is not None:
        e_new = np.where(unsourced, np.minimum(e_new, 0.0), e_new)
    return J_new, p_new, np.where(update[..., None], innovation, 0.0), e_new


def reference_step_for(
    est,
    J: np.ndarray,
    p: np.ndarray,
    flow: np.ndarray,
    dq: np.ndarray,
    evidence: np.ndarray | None = None,
    flow_prev: np.ndarray | None = None,
    unsourced: np.ndarray | None = None,
):
    """``reference_step`` from (J, p (P with a full covariance), evidence, the last frame's
    flow: zeros when not given, the source test's mask) with the parameters of ``est``, a
    DenseJacobianEstimator."""
    return reference_step(
        J,
        p,
        flow,
        dq,
        est.transport,
        est.q,
        est.r,
        est.p0,
        est.p_max,
        est.transport_p,
        est.fixed_point_iterations,
        est.max_flow,
        evidence,
        est.evidence_ratio,
        est.evidence_max,
        _decay(est, dq),
        est.entering == "keep",
        flow_prev,
        est.refuted_evidence,
        unsourced,
        est.contradicted_evidence,
        est.contradicted_motion,
        None if est.carry_deficit else new_content(flow, flow_prev, est.max_flow),
    )


def new_content(flow: np.ndarray, flow_prev: np.ndarray | None, max_flow: float) -> np.ndarray:
    """Where the (usable) flow differs from the last frame's (zeros: None) by more than
    ``CHANGED_SHARE`` of itself."""
    from dije_gym.estimator import CHANGED_SHARE

    flow = flow.astype(np.float64)
    now = np.where(np.all(np.abs(flow) <= max_flow, axis=-1, keepdims=True), flow, 0.0)
    prev = 0.0 if flow_prev is None else flow_prev.astype(np.float64)
    return np.sum((now - prev) ** 2, axis=-1) > CHANGED_SHARE**2 * np.sum(now**2, axis=-1)


def _decay(est, dq: np.ndarray) -> float:
    """The evidence lost this frame, from the definition (not ``est.decay_for``): the full decay
    from ``DECAY_DQ`` rad/frame, in proportion to |dq|^2 below it, none under ``min_dq``."""
    from dije_gym.estimator import DECAY_DQ

    moved = float(np.dot(dq, dq))
    if moved < est.min_dq**2:
        return 0.0
    return est.evidence_decay * min(1.0, moved / DECAY_DQ**2)
