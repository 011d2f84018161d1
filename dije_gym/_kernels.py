"""Compiled (numba) kernels: the DIJE estimator step (transport + Kalman update in one pass),
and the per-pixel and per-sample loops around it (Algorithm 2's assignment, Lloyd's k-means,
the motion gate, the tracker's bilinear sample).

Layout: flat views of the state, pixel-major (J: the 2 Nj values of a pixel, u row first, are
one run; p: Nj values), so that index arithmetic is plain. The joint displacement ``dq`` comes
as a tuple of Nj float32: numba compiles one specialisation per joint count, in which every
per-joint loop has a constant trip count and unrolls.

Speed (docs/estimator.md, ``dije-gym bench estimator-speed``; each of these was measured against the
version without it):

- Per row, the shifts s and then the sample corners and bilinear weights of every pixel are
  computed first, in loops the compiler vectorises across pixels; the per-pixel pass that
  gathers J and p and updates them comes after.
- The gathers load runs of values as tuples (``run2``, ``run4``: a pixel pair's whole run for
  Nj <= 4; ``run`` in runs of 8, 4 and 1 values beyond, for the registers) before storing
  anything: a store to an array the compiler cannot tell apart from J would order every later
  load after it. Then superword (SLP) vectorisation makes each run vector loads and its
  bilinear mix vector arithmetic. numba switches SLP off by default (since 0.57, after
  miscompilations with older LLVMs); ``call`` switches it on for these kernels' compilation
  only, and the tests hold the result to ``estimator_reference`` at 1e-5.
- The fixed-point transport iterates a whole row at a time, in two passes per iteration (the
  sample positions, vectorised with 32-bit index arithmetic, then the gathers, independent per
  pixel so that the CPU overlaps them), on a zero-padded predicted flow that needs no bounds
  branch.

Float32 throughout. Sample offsets are taken relative to the pixel (x0 = u + floor(-s)), which
keeps float32 exact to ~1e-7 of the shift: a float32 absolute coordinate near u = 300 would
only be good to 3e-5 px. Bilinear interpolation as ``estimator_reference.bilinear``: outside the
image J reads 0 and p reads p0. Floating-point reassociation is allowed, NaN/inf assumptions are
not (the non-finite-flow test needs them); ``error_model="numpy"`` drops the division's
ZeroDivisionError branch (the denominators are >= r > 0), which would block vectorisation.
``nogil`` so that a caller may run them beside other work.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.extending import overload

NONE, OBSERVED, PREDICTED, FIXED_POINT, HYBRID = 0, 1, 2, 3, 4
# Zero border of the fixed-point transport's predicted flow, px: clamping a sample into it reads
# the 0 that the reference reads outside the image.
PAD = 2
_FAST = {"contract", "reassoc", "nsz", "arcp"}
_jit = numba.njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
_inline = numba.njit(nogil=True, fastmath=_FAST, error_model="numpy", inline="always")
_COMPILED: set[tuple[str, int, tuple[bool, ...]]] = set()


def call(kernel, n_joints: int, *args):
    """Run ``kernel(*args)``; its first call per joint count (and per set of arguments given
    as None) compiles it (or loads it from numba's cache) with SLP vectorisation on."""
    # one key per specialisation: an argument given as None compiles one of its own
    key = (kernel.__name__, n_joints, tuple(arg is None for arg in args))
    if key in _COMPILED:
        return kernel(*args)
    previous = numba.config.SLP_VECTORIZE
    numba.config.SLP_VECTORIZE = 1
    try:
        out = kernel(*args)
    finally:
        numba.config.SLP_VECTORIZE = previous
    _COMPILED.add(key)
    return out


def _values(count: int, size: str):
    """The compiled body of ``run``: the ``count`` values from ``arr[start]`` as a tuple."""
    values = ", ".join(f"arr[start + {k}]" for k in range(count))
    scope: dict = {}
    exec(f"def impl(arr, start, {size}):\n    return ({values},)\n", scope)
    return scope["impl"]


def run(arr, start, n):
    """The ``n`` (a literal) values from ``arr[start]`` as a tuple."""
    raise NotImplementedError("compiled only: call it from a numba kernel")


@overload(run, inline="always")
def _run_literal(arr, start, n):
    if not isinstance(n, types.IntegerLiteral):
        return None  # numba retries with the literal
    return _values(n.literal_value, "n")


@_inline
def _mix(src, b00, b10, count, c, w00, w01, w10, w11, dst, n):
    """dst[c:c + n] from the runs of n (a literal) values at offset c of the four corners."""
    a0 = run(src, count * b00 + c, n)
    a1 = run(src, count * (b00 + 1) + c, n)
    a2 = run(src, count * b10 + c, n)
    a3 = run(src, count * (b10 + 1) + c, n)
    for k in range(n):
        dst[c + k] = w00 * a0[k] + w01 * a1[k] + w10 * a2[k] + w11 * a3[k]


@_inline
def _bilinear(src, b00, b10, count, w00, w01, w10, w11, dst):
    """dst[:count] = the bilinear mix of the ``count`` values a pixel of pixels b00, b00 + 1,
    b10 and b10 + 1 in ``src``: runs of eight values (one 256-bit vector), then four, then one
    by one (a whole pixel's run of many joints would not fit the registers)."""
    c = 0
    while c + 8 <= count:
        _mix(src, b00, b10, count, c, w00, w01, w10, w11, dst, 8)
        c += 8
    if c + 4 <= count:
        _mix(src, b00, b10, count, c, w00, w01, w10, w11, dst, 4)
        c += 4
    for k in range(c, count):
        dst[k] = (
            w00 * src[count * b00 + k]
            + w01 * src[count * (b00 + 1) + k]
            + w10 * src[count * b10 + k]
            + w11 * src[count * (b10 + 1) + k]
        )


def _run(times: int):
    """``run(arr, start, dq)``: the ``times * len(dq)`` values from ``arr[start]``, a tuple."""

    def run(arr, start, dq):
        raise NotImplementedError("compiled only: call it from a numba kernel")

    @overload(run, inline="always")
    def _impl(arr, start, dq):
        return _values(times * dq.count, "dq")

    return run


run1 = _run(1)  # p of one pixel
run2 = _run(2)  # J of one pixel, p of two
run4 = _run(4)  # J of two neighbouring pixels


@_inline
def _motion(J, i, dq):
    """(u, v) of J[i] @ dq, px: the motion pixel i's J predicts for dq."""
    nj = len(dq)
    a = run2(J, 2 * nj * i, dq)
    sx = np.float32(0.0)
    sy = np.float32(0.0)
    for j in range(nj):
        sx += a[j] * dq[j]
        sy += a[nj + j] * dq[j]
    return sx, sy


@_jit
def predicted_flow(J, dq, out):
    """out = J @ dq per pixel, px: J flat (n 2 Nj), out flat (2 n)."""
    for i in range(out.shape[0] // 2):
        out[2 * i], out[2 * i + 1] = _motion(J, i, dq)


@_jit
def padded_predicted_flow(J, dq, width, out):
    """The same into the interior of a flat (H + 2 PAD, W + 2 PAD, 2) array; its border stays 0."""
    nj = len(dq)
    m = 2 * nj
    height = J.shape[0] // (m * width)
    wp = width + 2 * PAD
    for v in range(height):
        for u in range(width):
            o = 2 * ((v + PAD) * wp + u + PAD)
            out[o], out[o + 1] = _motion(J, v * width + u, dq)


@_inline
def _predicted_row(pred, width, v, sx, sy):
    """s = pred(x) for every pixel of row v (the padded predicted flow's interior)."""
    row = 2 * ((v + PAD) * (width + 2 * PAD) + PAD)
    for u in range(width):
        sx[u] = pred[row + 2 * u]
        sy[u] = pred[row + 2 * u + 1]


@_inline
def _gather_row(pred, width, height, v, sx, sy, ox, oy, index, tx, ty):
    """o = pred(x - s) for every pixel of row v (o may be s: in place). Two passes: the sample
    positions (a loop the compiler vectorises), then the bilinear gathers (independent per
    pixel, so the CPU overlaps them). The clamps reach into pred's zero padding, which reads 0
    outside the image without a branch, and map NaN to it."""
    wp = width + 2 * PAD
    row = 2 * ((v + PAD) * wp + PAD)
    lo_y = np.float32(-(v + PAD))
    hi_y = np.float32(height - v)
    # 32-bit index arithmetic (a 4096^2 padded image stays below 2^31): it vectorises
    row32 = np.int32(row)
    wp2 = np.int32(2 * wp)
    for u in range(width):
        ax = -sx[u]
        ay = -sy[u]
        ax = ax if ax > np.float32(-(u + PAD)) else np.float32(-(u + PAD))
        ax = ax if ax < np.float32(width - u) else np.float32(width - u)
        ay = ay if ay > lo_y else lo_y
        ay = ay if ay < hi_y else hi_y
        fx = np.floor(ax)
        fy = np.floor(ay)
        tx[u] = ax - fx
        ty[u] = ay - fy
        index[u] = row32 + np.int32(2 * u) + np.int32(fy) * wp2 + np.int32(2) * np.int32(fx)
    for u in range(width):
        b = np.uint32(index[u])
        c = b + np.uint32(wp2)
        x0 = pred[b] + tx[u] * (pred[b + 2] - pred[b])
        x1 = pred[c] + tx[u] * (pred[c + 2] - pred[c])
        y0 = pred[b + 1] + tx[u] * (pred[b + 3] - pred[b + 1])
        y1 = pred[c + 1] + tx[u] * (pred[c + 3] - pred[c + 1])
        ox[u] = x0 + ty[u] * (x1 - x0)
        oy[u] = y0 + ty[u] * (y1 - y0)


@_inline
def _fixed_point_row(pred, width, height, v, iterations, sx, sy, index, tx, ty):
    """s <- pred(x - s) for every pixel of row v, started from s = pred(x)."""
    _predicted_row(pred, width, v, sx, sy)
    for _ in range(iterations):
        _gather_row(pred, width, height, v, sx, sy, sx, sy, index, tx, ty)


# A candidate source s traces the content when the predicted flow there leads back to the pixel:
# |P(x - s) - s|^2 <= TRACE_PX^2 + (TRACE_REL |s|)^2 (a limb's own J varies across it).
TRACE_PX = np.float32(1.0)
TRACE_REL = np.float32(0.25)


@_inline
def _judge(px, py, sx, sy, fx, fy, valid):
    """(traced, mismatch) of the candidate shift s with pred(x - s) = (px, py): whether it
    solves the backward warp, and |pred(x - s) - u|^2 (0 where u is not valid)."""
    ax = px - sx
    ay = py - sy
    traced = ax * ax + ay * ay <= TRACE_PX * TRACE_PX + TRACE_REL * TRACE_REL * (sx * sx + sy * sy)
    mismatch = np.float32(0.0)
    if valid:
        bx = px - fx
        by = py - fy
        mismatch = bx * bx + by * by
    return traced, mismatch


@_inline
def _hybrid_row(
    pred, flow, width, height, v, iterations, max_flow, sx, sy, untraced, work, index, tx, ty, mark
):
    """The hybrid transport's source shift s for every pixel of row v. Three candidates: the
    fixed-point shift (A), the observed flow u (B) and the predicted flow pred(x) (C, the
    paper's eq. 10). Of those that trace the content (``_judge``), the one whose J predicts u
    best (ties: A, then B); where none does, the content was uncovered this frame and C is
    taken (it samples what lay behind), with ``untraced`` set.

    Inside a limb A traces and predicts u. Where a limb's leading edge covers background, A
    converges on the background (0) and predicts no motion, B traces the limb and predicts u.
    Where its trailing edge uncovers background, A and C both fail to trace (A would land back
    on the limb and leave a ghost of its J). B wins for a person's motion only where J
    predicts that motion. ``work``: 10 rows of scratch; with ``mark`` (not None) work[9] is left
    holding each pixel's choice (0 A, 1 B, 2 C), and B's is not set without it."""
    cx, cy, ax, ay, bx, by, gx, gy, best, choice = (
        work[0],
        work[1],
        work[2],
        work[3],
        work[4],
        work[5],
        work[6],
        work[7],
        work[8],
        work[9],
    )
    row0 = v * width
    for u in range(width):
        fx = flow[2 * (row0 + u)]
        fy = flow[2 * (row0 + u) + 1]
        ok = abs(fx) <= max_flow and abs(fy) <= max_flow  # NaN fails too
        untraced[u] = np.float32(0.0) if ok else np.float32(-1.0)  # -1: u not valid
        bx[u] = fx if ok else np.float32(0.0)
        by[u] = fy if ok else np.float32(0.0)
    _predicted_row(pred, width, v, cx, cy)  # C = pred(x)
    _gather_row(pred, width, height, v, cx, cy, ax, ay, index, tx, ty)  # pred(x - C): A's first iterate
    for u in range(width):
        gx[u] = ax[u]
        gy[u] = ay[u]
    for _ in range(iterations - 1):
        _gather_row(pred, width, height, v, ax, ay, ax, ay, index, tx, ty)
    inf = np.float32(np.inf)
    for u in range(width):  # C judged; the result goes to (sx, sy)
        traced, mismatch = _judge(gx[u], gy[u], cx[u], cy[u], bx[u], by[u], untraced[u] == 0)
        sx[u] = cx[u]
        sy[u] = cy[u]
        choice[u] = np.float32(2.0)
        best[u] = mismatch if traced else inf
    _gather_row(pred, width, height, v, ax, ay, gx, gy, index, tx, ty)  # pred(x - A)
    for u in range(width):
        traced, mismatch = _judge(gx[u], gy[u], ax[u], ay[u], bx[u], by[u], untraced[u] == 0)
        if traced and mismatch <= best[u]:
            best[u] = mismatch
            choice[u] = np.float32(0.0)
            sx[u] = ax[u]
            sy[u] = ay[u]
    _gather_row(pred, width, height, v, bx, by, gx, gy, index, tx, ty)  # pred(x - B)
    for u in range(width):
        valid = untraced[u] == 0
        if valid:
            traced, mismatch = _judge(gx[u], gy[u], bx[u], by[u], bx[u], by[u], True)
            if traced and (mismatch < best[u] or (mismatch == best[u] and choice[u] == np.float32(2.0))):
                best[u] = mismatch
                if mark is not None:  # None compiles without it: the loop stays as it was
                    choice[u] = np.float32(1.0)
                sx[u] = bx[u]
                sy[u] = by[u]
        untraced[u] = np.float32(1.0) if best[u] == inf else np.float32(0.0)


@_inline
def _corners_row(shift_x, shift_y, v, width, corner_x, corner_y, weights):
    """The top-left source pixel and the bilinear weights of x - s for every pixel of row v.
    Offsets relative to the pixel keep float32 exact to ~1e-7 of the shift."""
    big = np.float32(1e6)
    one = np.float32(1.0)
    for u in range(width):
        # NaN or huge shifts would make the int conversion undefined: park them outside the
        # image, where J reads 0 and p reads p0, as the reference's sampling there does.
        ax = -shift_x[u] if abs(shift_x[u]) < big else np.float32(-2.0 - u)
        ay = -shift_y[u] if abs(shift_y[u]) < big else np.float32(-2.0 - v)
        floor_x = np.floor(ax)
        floor_y = np.floor(ay)
        tx = ax - floor_x
        ty = ay - floor_y
        corner_x[u] = u + np.int32(floor_x)
        corner_y[u] = v + np.int32(floor_y)
        weights[4 * u] = (one - tx) * (one - ty)
        weights[4 * u + 1] = tx * (one - ty)
        weights[4 * u + 2] = (one - tx) * ty
        weights[4 * u + 3] = tx * ty


@_jit
def step(
    J,
    p,
    flow,
    dq,
    pred,
    width,
    mode,
    iterations,
    q,
    r,
    p0,
    p_max,
    max_flow,
    transport_p,
    J_out,
    p_out,
    innovation,
    evidence,
    evidence_out,
    evidence_ratio,
    evidence_max,
    evidence_decay,
    keep_entering,
    flow_prev,
    refuted,
    contradicted,
    contradicted_motion,
    forgiven,
    P,
    P_out,
):
    """One estimator step on flat views: J, J_out (H W 2 Nj), p, p_out (H W Nj), flow and
    innovation (H W 2); ``pred`` is ``padded_predicted_flow``'s output (fixed_point only). Flow
    that is not finite or longer than ``max_flow`` px leaves the pixel's state as it was (and
    its ``innovation`` 0), and so does, with ``keep_entering``, a pixel whose predicted source
    x - J(x) dq lies outside the image; elsewhere ``innovation`` is u - J_{k|k-1} dq. With
    ``flow_prev`` (H W 2, the last frame's flow at the pixel; None: off), a pixel whose
    transported record is at most -``refuted`` gains only min(|J dq|^2, |J dq - flow_prev|^2).
    With ``contradicted`` > 0, a pixel whose flow goes against the motion J predicts (u . J dq
    < 0, |J dq|^2 >= ``contradicted_motion``) may fall to -``contradicted``, and a record below
    -``evidence_max`` is not pushed further by other losses. With ``forgiven`` (hybrid only; a
    flat uint8 mask, None: off), a record the observed flow carried (candidate B) to a pixel
    the mask marks, in [-``evidence_max``, 0), starts from 0. With ``P`` and ``P_out`` (H W Nj Nj,
    None: off) the filter's covariance is the full Nj x Nj matrix P of each pixel, transported as
    p is, updated along P dq and with its diagonal kept at most ``p_max``
    (``estimator_reference.reference_step``); ``p_out`` then gets its diagonal and ``p`` is unused."""
    nj = len(dq)
    m = 2 * nj
    height = p.shape[0] // (nj * width)
    one = np.float32(1.0)
    jt = np.empty(m, np.float32)
    pt = np.empty(nj, np.float32)
    nn = nj * nj
    full_t = np.empty(nn, np.float32)  # the transported P (full covariance)
    full_g = np.empty(nj, np.float32)  # P_{k|k-1} dq
    shift_x = np.zeros(width, np.float32)
    shift_y = np.zeros(width, np.float32)
    corner_x = np.zeros(width, np.int32)
    corner_y = np.zeros(width, np.int32)
    weights = np.zeros(4 * width, np.float32)
    sample_index = np.zeros(width, np.int32)
    sample_tx = np.zeros(width, np.float32)
    sample_ty = np.zeros(width, np.float32)
    work = np.zeros((10, width), np.float32)
    untraced = np.zeros(width, np.float32)
    for v in range(height):
        row0 = v * width
        if mode == FIXED_POINT:
            _fixed_point_row(
                pred, width, height, v, iterations, shift_x, shift_y, sample_index, sample_tx, sample_ty
            )
        elif mode == HYBRID:
            _hybrid_row(
                pred,
                flow,
                width,
                height,
                v,
                iterations,
                max_flow,
                shift_x,
                shift_y,
                untraced,
                work,
                sample_index,
                sample_tx,
                sample_ty,
                forgiven,
            )
        elif mode == PREDICTED:
            for u in range(width):
                shift_x[u], shift_y[u] = _motion(J, row0 + u, dq)
        elif mode == OBSERVED:
            for u in range(width):
                shift_x[u] = flow[2 * (row0 + u)]
                shift_y[u] = flow[2 * (row0 + u) + 1]
        if mode != NONE:
            _corners_row(shift_x, shift_y, v, width, corner_x, corner_y, weights)
        # The predicted flow C = J(x) dq: the hybrid transport left it in work[0:2], the
        # predicted one uses it as the shift.
        cx, cy = (shift_x, shift_y) if mode == PREDICTED else (work[0], work[1])
        if keep_entering and mode != HYBRID and mode != PREDICTED:
            for u in range(width):
                cx[u], cy[u] = _motion(J, row0 + u, dq)
        # Which pixels keep their state, in a loop of its own that the compiler vectorises:
        # flow that is not finite (NaN fails the test too) or too long, and with
        # keep_entering a predicted source outside the image. work[2] is free by now.
        keep = work[2]
        last_u = np.float32(width - 1)
        last_v = np.float32(height - 1)
        for u in range(width):
            fx = flow[2 * (row0 + u)]
            fy = flow[2 * (row0 + u) + 1]
            ok = (abs(fx) <= max_flow) & (abs(fy) <= max_flow)
            if keep_entering:
                ax = np.float32(u) - cx[u]
                ay = np.float32(v) - cy[u]
                ok = ok & (ax >= np.float32(0.0)) & (ax <= last_u) & (ay >= np.float32(0.0)) & (ay <= last_v)
            keep[u] = np.float32(0.0) if ok else np.float32(1.0)
        for u in range(width):
            i = row0 + u
            fx = flow[2 * i]
            fy = flow[2 * i + 1]
            if keep[u] > np.float32(0.5):
                for k in range(m):
                    J_out[m * i + k] = J[m * i + k]
                if P is None:
                    for j in range(nj):
                        p_out[nj * i + j] = p[nj * i + j]
                else:
                    for k in range(nn):
                        P_out[nn * i + k] = P[nn * i + k]
                    for j in range(nj):
                        p_out[nj * i + j] = P[nn * i + j * nj + j]
                evidence_out[i] = evidence[i]
                innovation[2 * i] = 0.0
                innovation[2 * i + 1] = 0.0
                continue
            if mode == NONE:
                own = run2(J, m * i, dq)
                for k in range(m):
                    jt[k] = own[k]
                for j in range(nj):
                    pt[j] = p[nj * i + j]
                if P is not None:
                    for k in range(nn):
                        full_t[k] = P[nn * i + k]
                et = evidence[i]
            else:
                # -- transport: J_{k|k-1} = interp(J_{k-1}, x - s)
                x0 = corner_x[u]
                y0 = corner_y[u]
                w00 = weights[4 * u]
                w01 = weights[4 * u + 1]
                w10 = weights[4 * u + 2]
                w11 = weights[4 * u + 3]
                if 0 <= x0 and x0 + 1 < width and 0 <= y0 and y0 + 1 < height:
                    b00 = y0 * width + x0
                    b10 = b00 + width
                    if nj <= 4:  # (a compile-time constant) two pixels' runs fit the registers
                        c0 = run4(J, m * b00, dq)
                        c1 = run4(J, m * b10, dq)
                        for k in range(m):
                            jt[k] = w00 * c0[k] + w01 * c0[m + k] + w10 * c1[k] + w11 * c1[m + k]
                    else:
                        _bilinear(J, b00, b10, m, w00, w01, w10, w11, jt)
                    if transport_p:
                        if P is not None:  # p is P's diagonal, written by the update
                            _bilinear(P, b00, b10, nn, w00, w01, w10, w11, full_t)
                        elif nj <= 4:
                            d0 = run2(p, nj * b00, dq)
                            d1 = run2(p, nj * b10, dq)
                            for j in range(nj):
                                pt[j] = w00 * d0[j] + w01 * d0[nj + j] + w10 * d1[j] + w11 * d1[nj + j]
                        else:
                            _bilinear(p, b00, b10, nj, w00, w01, w10, w11, pt)
                    # The record of the nearest source pixel: interpolating it would smear the
                    # arm's record onto the background its trailing edge uncovers.
                    top = w00 + w01 >= w10 + w11
                    left = w00 + w10 >= w01 + w11
                    et = evidence[(b00 if top else b10) + (0 if left else 1)]
                else:  # at or beyond the border: J reads 0, p reads p0, evidence 0 outside
                    for k in range(m):
                        jt[k] = 0.0
                    for j in range(nj):
                        pt[j] = 0.0
                    if P is not None:
                        for k in range(nn):
                            full_t[k] = 0.0
                    et = np.float32(0.0)
                    best_weight = np.float32(-1.0)
                    for dy in range(2):
                        yi = y0 + dy
                        for dx in range(2):
                            xi = x0 + dx
                            wt = weights[4 * u + 2 * dy + dx]
                            if 0 <= yi < height and 0 <= xi < width:
                                b = yi * width + xi
                                for k in range(m):
                                    jt[k] += wt * J[m * b + k]
                                for j in range(nj):
                                    pt[j] += wt * p[nj * b + j]
                                if P is not None:
                                    for k in range(nn):
                                        full_t[k] += wt * P[nn * b + k]
                                if wt > best_weight:
                                    best_weight = wt
                                    et = evidence[b]
                            else:
                                if wt > best_weight:
                                    best_weight = wt
                                    et = np.float32(0.0)
                                for j in range(nj):
                                    pt[j] += wt * p0
                                if P is not None:  # outside, P reads p0 I
                                    for j in range(nj):
                                        full_t[j * nj + j] += wt * p0
                if not transport_p:
                    for j in range(nj):
                        pt[j] = p[nj * i + j]
                    if P is not None:
                        for k in range(nn):
                            full_t[k] = P[nn * i + k]
            if mode == HYBRID and untraced[u] > np.float32(0.5) and et > np.float32(0.0):
                et = np.float32(0.0)  # uncovered content has no record of its own yet
            # a leading edge's source lost its record to the J it held a frame ago
            # (docs/estimator.md#the-last-strips-a-slowing-arm-covers); None compiles without it
            if forgiven is not None and mode == HYBRID and work[9][u] == np.float32(1.0) and forgiven[i]:
                et = np.float32(0.0) if et < np.float32(0.0) and et >= -evidence_max else et
            # -- Kalman prediction and update (from tuples: see run)
            jv = run2(jt, 0, dq)
            pv = run1(pt, 0, dq)
            e0 = fx
            e1 = fy
            denom = r
            if P is None:
                for j in range(nj):
                    e0 -= jv[j] * dq[j]
                    e1 -= jv[nj + j] * dq[j]
                    denom += (pv[j] + q) * (dq[j] * dq[j])
            else:  # P_{k|k-1} = P + q I; g = P_{k|k-1} dq; denom = dq^T g + r
                for j in range(nj):
                    e0 -= jv[j] * dq[j]
                    e1 -= jv[nj + j] * dq[j]
                    full_t[j * nj + j] += q
                for j in range(nj):
                    acc = np.float32(0.0)
                    for k in range(nj):
                        acc += full_t[j * nj + k] * dq[k]
                    full_g[j] = acc
                    denom += acc * dq[j]
            inv = one / denom
            innovation[2 * i] = e0
            innovation[2 * i + 1] = e1
            # evidence: the motion J predicted, less 1 / ratio times the part it missed
            mx = fx - e0
            my = fy - e1
            en = et + (mx * mx + my * my) - (e0 * e0 + e1 * e1) / evidence_ratio - evidence_decay
            # flow_prev None (the rule off) compiles a specialisation without this branch
            if flow_prev is not None and et <= -refuted:
                # the gain capped by what J predicted of the flow's change (refuted_evidence)
                cx0 = mx - flow_prev[2 * i]
                cx1 = my - flow_prev[2 * i + 1]
                excess = (mx * mx + my * my) - (cx0 * cx0 + cx1 * cx1)
                en = en - excess if excess > np.float32(0.0) else en
            en = en if en < evidence_max else evidence_max
            # selects, not branches: whether a pixel is contradicted follows no pattern
            against = (fx * mx + fy * my < np.float32(0.0)) & (mx * mx + my * my >= contradicted_motion)
            low = et if et < -evidence_max else -evidence_max
            deep = -contradicted if against else low
            floor = deep if contradicted > np.float32(0.0) else -evidence_max
            evidence_out[i] = en if en > floor else floor
            if P is None:
                for j in range(nj):
                    pj = pv[j] + q
                    gain = pj * dq[j] * inv
                    J_out[m * i + j] = jv[j] + e0 * gain
                    J_out[m * i + nj + j] = jv[nj + j] + e1 * gain
                    pn = pj - pj * gain * dq[j]
                    p_out[nj * i + j] = pn if pn < p_max else p_max
            else:
                for j in range(nj):
                    gain = full_g[j] * inv
                    J_out[m * i + j] = jv[j] + e0 * gain
                    J_out[m * i + nj + j] = jv[nj + j] + e1 * gain
                # P - g g^T / denom, then scaled by D P D (D diagonal <= 1, which keeps it
                # positive semi-definite) so that its diagonal is at most p_max
                for j in range(nj):
                    pn = full_t[j * nj + j] - full_g[j] * full_g[j] * inv
                    pt[j] = np.sqrt(p_max / pn) if pn > p_max else one
                for j in range(nj):
                    for k in range(nj):
                        pn = full_t[j * nj + k] - full_g[j] * full_g[k] * inv
                        P_out[nn * i + j * nj + k] = pn * pt[j] * pt[k]
                    p_out[nj * i + j] = P_out[nn * i + j * nj + j]


@numba.njit(nogil=True, fastmath=_FAST, inline="always")
def _nearest(data, i, w, centres):
    """Index of the centre nearest to w * data[i] (squared Euclidean)."""
    best = np.inf
    arg = 0
    for c in range(centres.shape[0]):
        acc = 0.0
        for j in range(data.shape[1]):
            diff = w * data[i, j] - centres[c, j]
            acc += diff * diff
        if acc < best:
            best = acc
            arg = c
    return arg


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def nearest_centre(data, centres, out):
    """out[i] = index of the centre nearest to data[i] (squared Euclidean): Algorithm 2."""
    for i in range(data.shape[0]):
        out[i] = _nearest(data, i, np.float32(1.0), centres)


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def lloyd(data, centres, iterations):
    """``iterations`` of Lloyd's k-means on ``centres`` (k, d) in place: every row of ``data``
    (n, d) to its nearest centre, then each centre to the mean of its rows (float64 sums); a
    centre without rows stays. One pass over the data an iteration, where a mean per cluster
    over a boolean mask took k (k-means was 6 ms a run of the RL envs' 5000 samples)."""
    n, d = data.shape
    k = centres.shape[0]
    sums = np.zeros((k, d), np.float64)
    counts = np.zeros(k, np.int64)
    for _ in range(iterations):
        sums[:] = 0.0
        counts[:] = 0
        for i in range(n):
            arg = _nearest(data, i, np.float32(1.0), centres)
            counts[arg] += 1
            for j in range(d):
                sums[arg, j] += data[i, j]
        for c in range(k):
            if counts[c] > 0:
                for j in range(d):
                    centres[c, j] = sums[c, j] / counts[c]


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def nearest_centre_weighted(data, evidence, inv_full, centres, out):
    """``nearest_centre`` of each row of ``data`` times its weight clip(evidence * inv_full, 0,
    1) (``self_recognition.evidence_weight``), without building the weighted array. Weight 0
    (most of the background) has one answer for all, the centre nearest to 0."""
    n, d = data.shape
    k = centres.shape[0]
    nearest_zero = 0
    smallest = np.inf
    for c in range(k):
        acc = 0.0
        for j in range(d):
            acc += centres[c, j] * centres[c, j]
        if acc < smallest:
            smallest = acc
            nearest_zero = c
    for i in range(n):
        w = evidence[i] * inv_full
        if w <= 0.0:
            out[i] = nearest_zero
            continue
        out[i] = _nearest(data, i, w if w < 1.0 else np.float32(1.0), centres)


@_jit
def motion_gate(
    flow, innovation, label, motion, predicted, unexplained, alpha, ratio, min_motion, first, moving_now, out
):
    """``self_recognition.MotionGate.update`` in one pass over the pixels (flat views): the
    energies |u|^2, |u - innovation|^2 and |innovation|^2 folded into their exponential
    averages (``first``: the averages start at this frame's), then the label with rejected
    pixels set to 0 (``label`` None: the verdict, 1 where kept); with ``moving_now`` a pixel is
    judged only while this frame's own energy is above ``min_motion`` too. Non-finite flow
    counts as no motion."""
    for i in range(out.shape[0]):
        fx = flow[2 * i]
        fy = flow[2 * i + 1]
        fx = fx if np.isfinite(fx) else np.float32(0.0)
        fy = fy if np.isfinite(fy) else np.float32(0.0)
        ix = innovation[2 * i]
        iy = innovation[2 * i + 1]
        ex = fx - ix
        ey = fy - iy
        m = fx * fx + fy * fy
        pr = ex * ex + ey * ey
        un = ix * ix + iy * iy
        now = (m > min_motion) | (pr > min_motion) | (not moving_now)
        if not first:
            m = motion[i] + alpha * (m - motion[i])
            pr = predicted[i] + alpha * (pr - predicted[i])
            un = unexplained[i] + alpha * (un - unexplained[i])
        motion[i] = m
        predicted[i] = pr
        unexplained[i] = un
        energy = m if m > pr else pr
        kept = 1 if label is None else label[i]
        out[i] = 0 if (now and energy > min_motion and un > ratio * energy) else kept


@numba.njit(cache=True, nogil=True)  # no fastmath: the bits of the numpy expressions it replaced
def usable_flow(flow, max_flow, flow_prev, changed_share_sq, usable, new):
    """On flat (2 n) views: usable = the flow, 0 at a pixel whose components are not both within
    +-``max_flow`` (NaN fails); with ``new`` (n uint8; None: not computed), 1 where
    |usable - flow_prev|^2 > ``changed_share_sq`` |usable|^2, each squared length summed as
    x^2 + y^2 in float32 (the estimator's ``carry_deficit=False`` test)."""
    for i in range(usable.shape[0] // 2):
        x = flow[2 * i]
        y = flow[2 * i + 1]
        ok = abs(x) <= max_flow and abs(y) <= max_flow
        x = x if ok else np.float32(0.0)
        y = y if ok else np.float32(0.0)
        usable[2 * i] = x
        usable[2 * i + 1] = y
        if new is not None:
            dx = x - flow_prev[2 * i]
            dy = y - flow_prev[2 * i + 1]
            new[i] = np.uint8(dx * dx + dy * dy > changed_share_sq * (x * x + y * y))


@numba.njit(cache=True, nogil=True)
def bilinear_at(field, x, y, scale):
    """``tracking.sample`` of a (H, W, K) field at the image pixel (x, y): the K values, float64.
    One call a sample, where numpy's dozen small-array operations took ~25 us (ten samples a
    tracker step). Without fastmath, and with numpy's precisions (the right-hand corners' weight
    in the field's own type, as a Python float times a float32 array is float32), it gives the
    bits of the numpy expression it replaced."""
    height, width = field.shape[0], field.shape[1]
    offset = 0.5 * (scale - 1)
    u = min(max((x - offset) / scale, 0.0), width - 1.0)
    v = min(max((y - offset) / scale, 0.0), height - 1.0)
    u0 = min(int(u), max(width - 2, 0))
    v0 = min(int(v), max(height - 2, 0))
    fu = u - u0
    fv = v - v0
    u1 = min(u0 + 1, width - 1)
    v1 = min(v0 + 1, height - 1)
    weight = field.dtype.type(fu)
    out = np.empty(field.shape[2], np.float64)
    for k in range(field.shape[2]):
        top = (1.0 - fu) * np.float64(field[v0, u0, k]) + np.float64(weight * field[v0, u1, k])
        bottom = (1.0 - fu) * np.float64(field[v1, u0, k]) + np.float64(weight * field[v1, u1, k])
        out[k] = (1.0 - fv) * top + fv * bottom
    return out


@numba.njit(cache=True, nogil=True)
def flow_fixed_point(field, x, y, sx, sy, scale, iterations):
    """``SelfPointTracker``'s measurement iteration s <- flow(p + s) (in image pixels: the
    field's values times ``scale``) from s, ``iterations`` times, with ``bilinear_at``: (sx, sy,
    whether every iterate was finite; it stops at the first that is not). One call where each
    iteration's sample was one, with the same bits."""
    factor = float(scale)
    for _ in range(iterations):
        values = bilinear_at(field, x + sx, y + sy, scale)
        sx = values[0] * factor
        sy = values[1] * factor
        if not (np.isfinite(sx) and np.isfinite(sy)):
            return sx, sy, False
    return sx, sy, True
