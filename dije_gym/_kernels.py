"""Compiled (numba) kernels of the DIJE estimator step: transport + Kalman update in one pass.

Plain loops over pixels on flat views (pixel, 2 * Nj) of the state, so that the 2 Nj values of
a pixel are one contiguous run the compiler vectorises. State in float32; sample coordinates
in float64 (a float32 coordinate near u = 300 is only good to 3e-5 px, which would cost the
1e-5 agreement with ``estimator_reference``). Bilinear interpolation exactly as
``estimator_reference.bilinear``: outside the image J reads 0 and p reads p0. Floating-point
reassociation is allowed, NaN/inf assumptions are not (the non-finite-flow test needs them).
``nogil`` so that a caller may run them beside other work.
"""

from __future__ import annotations

import numba
import numpy as np

NONE, OBSERVED, PREDICTED, FIXED_POINT = 0, 1, 2, 3
# Fixed-point transport stops iterating once s moved less than this (px): where the iteration
# contracts, J then differs from the full iteration count's by |grad J| * 1e-6, far below the
# 1e-5 agreement with the reference.
CONVERGED_PX = 1e-6
_FAST = {"contract", "reassoc", "nsz", "arcp"}


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def predicted_flow(J, dq, out):
    """out[i] = J[i] @ dq on flat views: J (n, 2 Nj), out (n, 2), px, accumulated in float64
    when ``out`` is (the fixed-point transport iterates on it: it amplifies rounding)."""
    n, m = J.shape
    nj = m // 2
    for i in range(n):
        a = out.dtype.type(0.0)
        b = out.dtype.type(0.0)
        for j in range(nj):
            a += J[i, j] * dq[j]
            b += J[i, nj + j] * dq[j]
        out[i, 0] = a
        out[i, 1] = b


@numba.njit(cache=True, nogil=True, inline="always")
def _sample2(field, width, height, x, y):
    """Bilinear sample of a flat (H W, 2) field at float64 (x, y), 0 outside."""
    x0 = int(np.floor(x))
    y0 = int(np.floor(y))
    fx = x - x0
    fy = y - y0
    if 0 <= x0 and x0 + 1 < width and 0 <= y0 and y0 + 1 < height:  # inside: no per-corner tests
        b00 = y0 * width + x0
        b10 = b00 + width
        w00 = (1.0 - fx) * (1.0 - fy)
        w01 = fx * (1.0 - fy)
        w10 = (1.0 - fx) * fy
        w11 = fx * fy
        a = w00 * field[b00, 0] + w01 * field[b00 + 1, 0] + w10 * field[b10, 0] + w11 * field[b10 + 1, 0]
        b = w00 * field[b00, 1] + w01 * field[b00 + 1, 1] + w10 * field[b10, 1] + w11 * field[b10 + 1, 1]
        return a, b
    a = 0.0
    b = 0.0
    for dy in range(2):
        yi = y0 + dy
        if yi < 0 or yi >= height:
            continue
        wy = fy if dy else 1.0 - fy
        for dx in range(2):
            xi = x0 + dx
            if xi < 0 or xi >= width:
                continue
            w = wy * (fx if dx else 1.0 - fx)
            a += w * field[yi * width + xi, 0]
            b += w * field[yi * width + xi, 1]
    return a, b


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _row_sources(flow, pred, row0, width, height, v, mode, iterations, x0, y0, w):
    """Where the content of row ``v`` was a frame ago: integer corners and bilinear weights.

    A separate loop without gathers (but in fixed-point mode) so that it vectorises; float
    to int conversions per pixel were half the cost of a fused loop.
    """
    for u in range(width):
        i = row0 + u
        if mode == OBSERVED:
            sx, sy = np.float64(flow[i, 0]), np.float64(flow[i, 1])
        else:
            sx, sy = np.float64(pred[i, 0]), np.float64(pred[i, 1])
        if mode == FIXED_POINT:
            for _ in range(iterations):
                nx, ny = _sample2(pred, width, height, u - sx, v - sy)
                done = abs(nx - sx) < CONVERGED_PX and abs(ny - sy) < CONVERGED_PX
                sx, sy = nx, ny
                if done:  # a further iteration would move s by less than this: skip it
                    break
        x = u - sx
        y = v - sy
        # NaN or huge shifts would make the int conversion undefined: park them outside the
        # image, where J reads 0 and p reads p0, as the reference's sampling there does.
        x = x if abs(x) < 1e9 else -2.0
        y = y if abs(y) < 1e9 else -2.0
        fx = np.floor(x)
        fy = np.floor(y)
        ax = x - fx
        ay = y - fy
        x0[u] = int(fx)
        y0[u] = int(fy)
        w[u, 0] = np.float32((1.0 - ax) * (1.0 - ay))
        w[u, 1] = np.float32(ax * (1.0 - ay))
        w[u, 2] = np.float32((1.0 - ax) * ay)
        w[u, 3] = np.float32(ax * ay)


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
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
):
    """One estimator step on flat views: J, J_out (H W, 2 Nj) with the u row first, p, p_out
    (H W, Nj), flow and ``pred`` = J @ dq (H W, 2). Flow that is not finite or longer than
    ``max_flow`` px leaves the pixel's state as it was (and its ``innovation`` 0); elsewhere
    ``innovation`` (H W, 2) is the flow the transported J did not predict, u - J_{k|k-1} dq."""
    n, m = J.shape
    nj = m // 2
    height = n // width
    jt = np.empty(m, np.float32)
    pp = np.empty(nj, np.float32)
    x0s = np.zeros(width, np.int64)
    y0s = np.zeros(width, np.int64)
    ws = np.zeros((width, 4), np.float32)
    dq2 = dq * dq
    for v in range(height):
        row0 = v * width
        if mode != NONE:
            _row_sources(flow, pred, row0, width, height, v, mode, iterations, x0s, y0s, ws)
        for u in range(width):
            i = row0 + u
            fx = flow[i, 0]
            fy = flow[i, 1]
            if not (abs(fx) <= max_flow and abs(fy) <= max_flow):  # NaN fails too: keep the state
                for k in range(m):
                    J_out[i, k] = J[i, k]
                for j in range(nj):
                    p_out[i, j] = p[i, j]
                innovation[i, 0] = 0.0
                innovation[i, 1] = 0.0
                continue
            # -- transport: J_{k|k-1} = interp(J_{k-1}, x - s)
            if mode == NONE:
                for k in range(m):
                    jt[k] = J[i, k]
                for j in range(nj):
                    pp[j] = p[i, j]
            else:
                x0 = x0s[u]
                y0 = y0s[u]
                w00, w01, w10, w11 = ws[u, 0], ws[u, 1], ws[u, 2], ws[u, 3]
                if 0 <= x0 and x0 + 1 < width and 0 <= y0 and y0 + 1 < height:
                    b00 = y0 * width + x0
                    b10 = b00 + width
                    for k in range(m):
                        jt[k] = w00 * J[b00, k] + w01 * J[b00 + 1, k] + w10 * J[b10, k] + w11 * J[b10 + 1, k]
                    if transport_p:
                        for j in range(nj):
                            pp[j] = (
                                w00 * p[b00, j] + w01 * p[b00 + 1, j] + w10 * p[b10, j] + w11 * p[b10 + 1, j]
                            )
                else:  # at or beyond the border: J reads 0 and p reads p0 outside
                    for k in range(m):
                        jt[k] = 0.0
                    for j in range(nj):
                        pp[j] = 0.0
                    for dy in range(2):
                        yi = y0 + dy
                        for dx in range(2):
                            xi = x0 + dx
                            wt = ws[u, 2 * dy + dx]
                            if 0 <= yi < height and 0 <= xi < width:
                                b = yi * width + xi
                                for k in range(m):
                                    jt[k] += wt * J[b, k]
                                for j in range(nj):
                                    pp[j] += wt * p[b, j]
                            else:
                                for j in range(nj):
                                    pp[j] += wt * p0
                if not transport_p:
                    for j in range(nj):
                        pp[j] = p[i, j]
            # -- Kalman prediction and update
            e0 = fx
            e1 = fy
            denom = r
            for j in range(nj):
                pp[j] += q
                e0 -= jt[j] * dq[j]
                e1 -= jt[nj + j] * dq[j]
                denom += pp[j] * dq2[j]
            inv = np.float32(1.0) / denom
            innovation[i, 0] = e0
            innovation[i, 1] = e1
            for j in range(nj):
                gain = pp[j] * dq[j] * inv
                J_out[i, j] = jt[j] + e0 * gain
                J_out[i, nj + j] = jt[nj + j] + e1 * gain
                pn = pp[j] - pp[j] * gain * dq[j]
                p_out[i, j] = pn if pn < p_max else p_max


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def nearest_centre(data, centres, out):
    """out[i] = index of the centre nearest to data[i] (squared Euclidean): Algorithm 2."""
    n, d = data.shape
    k = centres.shape[0]
    for i in range(n):
        best = np.inf
        arg = 0
        for c in range(k):
            acc = 0.0
            for j in range(d):
                diff = data[i, j] - centres[c, j]
                acc += diff * diff
            if acc < best:
                best = acc
                arg = c
        out[i] = arg
