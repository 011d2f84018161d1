"""``ChangedDIS``: DIS optical flow (Kroeger et al., ECCV 2016) that searches only the patches
whose pixels changed between the frames: the ``dis_changed`` flow backend.

A still camera sees most of the scene unchanged from one frame to the next (the floor, the
walls; on the RL grid of the walking-person Reach a median 38-51 % of DIS's 8 x 8 patches
hold a changed pixel). Where a patch and the pixels beside it are exactly the same in both
frames, the zero flow matches it perfectly, and the still test (``dije_gym.flow``) zeroes the
flow there anyway. So every pyramid level runs DIS's inverse search and its densification on
the patches that hold a changed pixel or touch one (the frames' difference dilated by 3 x 3)
and gives the others the zero flow: a patch search of 12 gradient-descent iterations with two
spatial-propagation passes is the larger part of DIS's time.

Everything else is OpenCV's DIS as ``dis_lean`` configures it (``cv2.DISOpticalFlow``, medium
preset, 8 px patches, no variational refinement): the same pyramid (``INTER_AREA`` halvings,
the coarsest level from the frame size), 3 x 3 Sobel gradients, mean-normalised patches, the
inverse-compositional step with the Sobel-scaled structure tensor, the two propagation passes
in 8 fixed stripes with the gradient descent stopping when the patch's SSD stops falling, a
patch's result dropped where it moved more than a patch size, and the densification weighted
by 1 / max(1, |I1(x + u) - I0(x)|). On the flow benchmark's frame pairs (``dije-gym bench
flow``) its end-point errors agree with ``dis_lean``'s to the third decimal (docs/performance.md).

Speed: the frames are copied into float32 buffers whose row length is a compile-time constant
(``ROW``), so that the 8 x 8 patch loops unroll into vector loads at constant offsets (with the
row length a run-time value the same loops took about twice as long); each patch's
densification is one bilinear sample with constant weights over its 8 x 8 pixels. A level's
buffers, gradients and changed patches come from one compiled pass over its frames
(``load_level``), and the finest level's densification writes the interleaved flow it returns.
"""

from __future__ import annotations

import cv2
import numpy as np

# the estimator kernels' compile options (cached, float reassociation, no NaN assumptions)
from dije_gym._kernels import _inline, _jit

PATCH = 8  # px, the patch size, compiled in
BORDER = 16  # px of replicated border around the frame the patches are sampled from (OpenCV's)
# floats a row of every buffer: a constant so that patch offsets compile to constants; not a
# power of two, so that the rows a patch spans fall in different cache sets
ROW = 528
MAX_WIDTH = ROW - 2 * BORDER - 1  # px, the widest pyramid level that fits
STRIPES = 8  # the propagation passes run within fixed stripes of patch rows, as OpenCV's do
EPS = np.float32(0.001)
INF = np.float32(1e10)

# cv2.DISOpticalFlow's settings: the ones this implementation takes, with their defaults (the
# dis_lean backend's), and the ones it has fixed.
VARIABLE = {"FinestScale": 1, "PatchStride": 5, "GradientDescentIterations": 12}
FIXED = {
    "PatchSize": PATCH,
    "UseMeanNormalization": True,
    "UseSpatialPropagation": True,
    "VariationalRefinementIterations": 0,
}
# Settings of the variational refinement, which does not run (0 iterations): kept as given.
UNUSED = {
    "VariationalRefinementAlpha": 20.0,
    "VariationalRefinementDelta": 5.0,
    "VariationalRefinementGamma": 10.0,
}


@_inline
def _reflect(k, n):
    """Index k of a row or column of n px with OpenCV's default border (reflect 101)."""
    return -k if k < 0 else (2 * n - 2 - k if k >= n else k)


@_inline
def _sobel(up, row, down, xm, x, xp):
    """The 3 x 3 Sobel derivatives (x, y) at column x of a row, from the rows above and below and
    the columns xm and xp beside x: sums of integers, exact in float32 (float arithmetic on the
    uint8 loads vectorises)."""
    f = np.float32
    gx = (f(up[xp]) - f(up[xm])) + f(2.0) * (f(row[xp]) - f(row[xm])) + (f(down[xp]) - f(down[xm]))
    gy = (f(down[xm]) - f(up[xm])) + f(2.0) * (f(down[x]) - f(up[x])) + (f(down[xp]) - f(up[xp]))
    return gx, gy


@_jit
def load_level(I0, I1, stride, P0, P1, GX, GY, active, area):
    """One pass over the two uint8 frames of a level: P0 = I0 and P1 = I1 with ``BORDER`` px
    replicated around it (float32, ``ROW`` floats a row); GX, GY = I0's 3 x 3 Sobel gradients
    (``cv2.spatialGradient``'s, reflect-101 border); active[a, b] = whether patch (a, b) or a
    pixel beside it changed (|I0 - I1| dilated by 3 x 3, the image's border adding nothing),
    through ``area`` (h + 1, w + 1) int32, the changed pixels' summed-area table, whose first
    row and column must be 0. Exact arithmetic throughout (integers, and float32 sums of
    them): the values are those of the OpenCV calls the level took before (copies,
    ``copyMakeBorder``, ``spatialGradient``, ``absdiff`` and ``dilate``), to the bit."""
    h, w = I0.shape
    for y in range(h):
        up, row, down = I0[_reflect(y - 1, h)], I0[y], I0[_reflect(y + 1, h)]
        o = y * ROW
        for x in range(w):
            P0[o + x] = np.float32(row[x])
        # the interior in a loop without the border's branches, which the compiler vectorises
        gx, gy = GX[o + 1 : o + w - 1], GY[o + 1 : o + w - 1]
        for x in range(w - 2):
            gx[x], gy[x] = _sobel(up, row, down, x, x + 1, x + 2)
        for x in (0, w - 1):
            GX[o + x], GY[o + x] = _sobel(up, row, down, _reflect(x - 1, w), x, _reflect(x + 1, w))
    for yy in range(h + 2 * BORDER):
        src = I1[min(max(yy - BORDER, 0), h - 1)]
        o = yy * ROW + BORDER
        for x in range(w):
            P1[o + x] = np.float32(src[x])
        for k in range(1, BORDER + 1):
            P1[o - k] = np.float32(src[0])
            P1[o + w - 1 + k] = np.float32(src[w - 1])
    # a summed-area table of the changed pixels: a patch's window is then four reads
    for y in range(h):
        run = np.int32(0)
        for x in range(w):
            run += np.int32(I0[y, x] != I1[y, x])
            area[y + 1, x + 1] = area[y, x + 1] + run
    hs, ws = active.shape
    for a in range(hs):
        y0 = max(a * stride - 1, 0)
        y1 = min(a * stride + PATCH + 1, h)
        for b in range(ws):
            x0 = max(b * stride - 1, 0)
            x1 = min(b * stride + PATCH + 1, w)
            active[a, b] = area[y1, x1] - area[y0, x1] - area[y1, x0] + area[y0, x0] > 0


@_inline
def _source(i, j, ux, uy, h, w):
    """Offset in the bordered frame of the top-left source pixel of the patch at (i, j)
    displaced by u (clamped so that the patch stays within the border), and its bilinear
    weights."""
    bsz = np.float32(BORDER)
    one = np.float32(1.0)
    fi = min(max(np.float32(i) + uy + bsz, bsz - np.float32(PATCH) + one), bsz + np.float32(h) - one)
    fj = min(max(np.float32(j) + ux + bsz, bsz - np.float32(PATCH) + one), bsz + np.float32(w) - one)
    ti = fi - np.floor(fi)
    tj = fj - np.floor(fj)
    return int(fi) * ROW + int(fj), (one - ti) * (one - tj), (one - ti) * tj, ti * (one - tj), ti * tj


@_inline
def _sample(P, o, w00, w01, w10, w11):
    """The bilinear sample of P with top-left pixel P[o] and its weights."""
    return w00 * P[o] + w01 * P[o + 1] + w10 * P[o + ROW] + w11 * P[o + ROW + 1]


@_inline
def _sums(P0, P1, GX, GY, o0, o1, w00, w01, w10, w11, gradient):
    """Sums over the patch at P0[o0], against P1 sampled from P1[o1], of the difference and its
    square, and with ``gradient`` (a constant: the branch compiles away) of its products with
    I0's gradients (a gradient-descent step's; 0 without)."""
    sd = np.float32(0.0)
    sq = np.float32(0.0)
    gx = np.float32(0.0)
    gy = np.float32(0.0)
    for a in range(PATCH):
        p0 = o0 + a * ROW
        p1 = o1 + a * ROW
        for b in range(PATCH):
            d = (
                w00 * P1[p1 + b]
                + w01 * P1[p1 + b + 1]
                + w10 * P1[p1 + ROW + b]
                + w11 * P1[p1 + ROW + b + 1]
                - P0[p0 + b]
            )
            sd += d
            sq += d * d
            if gradient:
                gx += d * GX[p0 + b]
                gy += d * GY[p0 + b]
    return sd, sq, gx, gy


@_inline
def _ssd(P0, P1, o0, o1, w00, w01, w10, w11):
    """Mean-normalised SSD of the patch at P0[o0] against P1 sampled from P1[o1]."""
    sd, sq, _, _ = _sums(P0, P1, P0, P0, o0, o1, w00, w01, w10, w11, False)
    return sq - sd * sd / np.float32(PATCH * PATCH)


@_inline
def _better(P0, P1, o0, i, j, h, w, best, sx, sy, cx, cy):
    """(SSD, flow) of the better of the patch's current flow s (its SSD ``best``) and the
    candidate c (s where they tie)."""
    o1, w00, w01, w10, w11 = _source(i, j, cx, cy, h, w)
    cur = _ssd(P0, P1, o0, o1, w00, w01, w10, w11)
    return (cur, cx, cy) if cur < best else (best, sx, sy)


@_jit
def _search(P0, P1, GX, GY, h, w, Ux, Uy, active, stride, iterations, Sx, Sy):
    """DIS's patch inverse search on the active patches, started from the coarser level's flow
    (Ux, Uy) at each patch's centre: two passes (forwards, then backwards) in ``STRIPES``
    stripes, each patch trying its neighbours' flows first; the others get 0 in (Sx, Sy)."""
    hs, ws = active.shape
    half = PATCH // 2
    n = np.float32(PATCH * PATCH)
    # the structure tensor and the gradients' sums of each active patch
    tensor = np.zeros((hs, ws, 5), np.float32)
    for a in range(hs):
        for b in range(ws):
            Sx[a, b] = 0.0
            Sy[a, b] = 0.0
            if not active[a, b]:
                continue
            o = a * stride * ROW + b * stride
            xx = np.float32(0.0)
            yy = np.float32(0.0)
            xy = np.float32(0.0)
            x = np.float32(0.0)
            y = np.float32(0.0)
            for p in range(PATCH):
                for q in range(PATCH):
                    gx = GX[o + p * ROW + q]
                    gy = GY[o + p * ROW + q]
                    xx += gx * gx
                    yy += gy * gy
                    xy += gx * gy
                    x += gx
                    y += gy
            tensor[a, b, 0] = xx
            tensor[a, b, 1] = yy
            tensor[a, b, 2] = xy
            tensor[a, b, 3] = x
            tensor[a, b, 4] = y
    inner = iterations // 2
    stripe = (hs + STRIPES - 1) // STRIPES
    for it in range(2):
        d = 1 if it == 0 else -1
        for s in range(STRIPES):
            lo = min(s * stripe, hs)
            hi = min((s + 1) * stripe, hs)
            for k in range(hi - lo):
                a = lo + k if it == 0 else hi - 1 - k
                i = a * stride
                for kk in range(ws):
                    b = kk if it == 0 else ws - 1 - kk
                    if not active[a, b]:
                        continue
                    j = b * stride
                    o0 = i * ROW + j
                    if it == 0:
                        Sx[a, b] = Ux[i + half, j + half]
                        Sy[a, b] = Uy[i + half, j + half]
                    o1, w00, w01, w10, w11 = _source(i, j, Sx[a, b], Sy[a, b], h, w)
                    best = _ssd(P0, P1, o0, o1, w00, w01, w10, w11)
                    if kk > 0:  # the neighbour this pass came from, in the row
                        best, Sx[a, b], Sy[a, b] = _better(
                            P0, P1, o0, i, j, h, w, best, Sx[a, b], Sy[a, b], Sx[a, b - d], Sy[a, b - d]
                        )
                    if k > 0:  # and in the column, within the stripe
                        best, Sx[a, b], Sy[a, b] = _better(
                            P0, P1, o0, i, j, h, w, best, Sx[a, b], Sy[a, b], Sx[a - d, b], Sy[a - d, b]
                        )
                    ux = Sx[a, b]
                    uy = Sy[a, b]
                    det = tensor[a, b, 0] * tensor[a, b, 1] - tensor[a, b, 2] * tensor[a, b, 2]
                    if abs(det) < EPS:
                        det = EPS
                    i11 = tensor[a, b, 1] / det
                    i12 = -tensor[a, b, 2] / det
                    i22 = tensor[a, b, 0] / det
                    prev = INF
                    for _ in range(inner):
                        o1, w00, w01, w10, w11 = _source(i, j, ux, uy, h, w)
                        sd, sq, gx, gy = _sums(P0, P1, GX, GY, o0, o1, w00, w01, w10, w11, True)
                        dux = gx - sd * tensor[a, b, 3] / n
                        duy = gy - sd * tensor[a, b, 4] / n
                        ux -= i11 * dux + i12 * duy
                        uy -= i12 * dux + i22 * duy
                        ssd = sq - sd * sd / n
                        if ssd >= prev:  # the patch stopped matching better
                            break
                        prev = ssd
                    if (ux - Sx[a, b]) ** 2 + (uy - Sy[a, b]) ** 2 <= np.float32(PATCH * PATCH):
                        Sx[a, b] = ux
                        Sy[a, b] = uy


@_jit
def _densify(P0, P1, h, w, active, stride, Sx, Sy, acc, Ux, Uy, U):
    """The dense flow (Ux, Uy), and interleaved in U (h, w, 2) unless None: at each pixel the
    mean of the flows of the patches that cover it, each weighed by 1 / max(1, |I1(x + u) -
    I0(x)|); the last row and column of patches reach the border. An inactive patch (u = 0 on
    unchanged pixels) weighs 1."""
    hs, ws = active.shape
    su, sv, sc = acc[0], acc[1], acc[2]
    for i in range(h):
        for j in range(w):
            su[i * ROW + j] = 0.0
            sv[i * ROW + j] = 0.0
            sc[i * ROW + j] = 0.0
    lim_j = np.float32(w) - np.float32(1.0) - EPS
    lim_i = np.float32(h) - np.float32(1.0) - EPS
    one = np.float32(1.0)
    base = BORDER * ROW + BORDER  # P1's offset of the frame's pixel (0, 0)
    for a in range(hs):
        i = a * stride
        rows = PATCH if a < hs - 1 else h - i
        for b in range(ws):
            j = b * stride
            cols = PATCH if b < ws - 1 else w - j
            if not active[a, b]:
                for p in range(rows):
                    for q in range(cols):
                        sc[(i + p) * ROW + j + q] += one
                continue
            ux = Sx[a, b]
            uy = Sy[a, b]
            fj = np.float32(j) + ux
            fi = np.float32(i) + uy
            inside = (
                fj >= 0
                and fj + np.float32(cols - 1) <= lim_j
                and fi >= 0
                and fi + np.float32(rows - 1) <= lim_i
            )
            if inside and rows == PATCH and cols == PATCH:  # one set of weights for the patch
                jl = int(fj)
                il = int(fi)
                tj = fj - np.float32(jl)
                ti = fi - np.float32(il)
                w00 = (one - tj) * (one - ti)
                w01 = tj * (one - ti)
                w10 = (one - tj) * ti
                w11 = tj * ti
                o1 = base + il * ROW + jl
                o0 = i * ROW + j
                for p in range(PATCH):
                    p1 = o1 + p * ROW
                    p0 = o0 + p * ROW
                    for q in range(PATCH):
                        value = _sample(P1, p1 + q, w00, w01, w10, w11)
                        coef = one / max(one, abs(value - P0[p0 + q]))
                        su[p0 + q] += coef * ux
                        sv[p0 + q] += coef * uy
                        sc[p0 + q] += coef
                continue
            for p in range(rows):  # each pixel's sample clamped into the frame
                for q in range(cols):
                    jm = min(max(np.float32(j + q) + ux, np.float32(0.0)), lim_j)
                    im = min(max(np.float32(i + p) + uy, np.float32(0.0)), lim_i)
                    jl = int(jm)
                    il = int(im)
                    tj = jm - np.float32(jl)
                    ti = im - np.float32(il)
                    o1 = base + il * ROW + jl
                    value = _sample(
                        P1, o1, (one - tj) * (one - ti), tj * (one - ti), (one - tj) * ti, tj * ti
                    )
                    o0 = (i + p) * ROW + j + q
                    coef = one / max(one, abs(value - P0[o0]))
                    su[o0] += coef * ux
                    sv[o0] += coef * uy
                    sc[o0] += coef
    for i in range(h):
        for j in range(w):
            Ux[i, j] = su[i * ROW + j] / sc[i * ROW + j]
            Uy[i, j] = sv[i * ROW + j] / sc[i * ROW + j]
    if U is None:
        return
    # a loop of its own: the divisions stored to U directly compile to other roundings
    for i in range(h):
        for j in range(w):
            U[i, j, 0] = Ux[i, j]
            U[i, j, 1] = Uy[i, j]


class _Level:
    """One pyramid level's buffers, kept between calls."""

    def __init__(self, height: int, width: int, stride: int) -> None:
        self.height, self.width = height, width
        rows, cols = 1 + (height - PATCH) // stride, 1 + (width - PATCH) // stride
        self.P0 = np.zeros(height * ROW + ROW, np.float32)  # I0 (the frame the flow is at)
        self.P1 = np.zeros((height + 2 * BORDER) * ROW + ROW, np.float32)  # I1, bordered
        self.GX = np.zeros(height * ROW + ROW, np.float32)
        self.GY = np.zeros(height * ROW + ROW, np.float32)
        self.acc = np.zeros((3, height * ROW + ROW), np.float32)
        self.active = np.zeros((rows, cols), np.bool_)
        self.area = np.zeros((height + 1, width + 1), np.int32)
        self.Sx = np.zeros((rows, cols), np.float32)
        self.Sy = np.zeros((rows, cols), np.float32)

    def load(self, I0: np.ndarray, I1: np.ndarray, stride: int) -> None:
        load_level(I0, I1, stride, self.P0, self.P1, self.GX, self.GY, self.active, self.area)


def _accessors(cls):
    """cv2.DISOpticalFlow's ``getX`` / ``setX`` for every setting of the class's tables (so that
    ``OpenCVFlow`` configures and copies either alike)."""
    for name in (*VARIABLE, *FIXED, *UNUSED):
        setattr(cls, f"get{name}", lambda self, name=name: self._settings[name])
        setattr(cls, f"set{name}", lambda self, value, name=name: self._set(name, value))
    return cls


@_accessors
class ChangedDIS:
    """``calc(I0, I1)``: the flow (H, W, 2) float32 from uint8 grey I0 to I1, at I0's pixels, as
    ``cv2.DISOpticalFlow.calc`` with ``dis_lean``'s settings gives it (module doc). Settings
    through OpenCV's setters: ``FinestScale``, ``PatchStride`` and ``GradientDescentIterations``;
    the patch size (8), mean normalisation, spatial propagation and no variational refinement
    are fixed (a setter given another value raises ValueError). No initial flow."""

    def __init__(self) -> None:
        self._settings = {**VARIABLE, **FIXED, **UNUSED}
        self._levels: dict[tuple[int, int], _Level] = {}

    def _set(self, name: str, value) -> None:
        if name in FIXED and value != FIXED[name]:
            raise ValueError(
                f"dis_changed has {name} fixed at {FIXED[name]!r}, got {value!r}; its settings are "
                f"{', '.join(VARIABLE)} (use dis_lean for others)"
            )
        self._settings[name] = value
        if name == "PatchStride":
            self._levels.clear()

    def calc(self, I0: np.ndarray, I1: np.ndarray, flow: np.ndarray | None = None) -> np.ndarray:
        if flow is not None:
            raise ValueError("dis_changed takes no initial flow (the guided run uses OpenCV's DIS)")
        if I0.shape != I1.shape or I0.dtype != np.uint8 or I0.ndim != 2:
            raise ValueError(f"frames must be uint8 grey of one shape, got {I0.shape} and {I1.shape}")
        height, width = I0.shape
        finest = self._settings["FinestScale"]
        stride = self._settings["PatchStride"]
        coarsest = min(
            int(np.log(max(width, height) / (4.0 * PATCH)) / np.log(2.0) + 0.5),
            int(np.log(min(width, height) / PATCH) / np.log(2.0)),
        )
        if coarsest < finest:
            raise ValueError(f"frames of {width}x{height} px are too small for DIS at FinestScale {finest}")
        if width >> finest > MAX_WIDTH:
            raise ValueError(
                f"dis_changed takes frames up to {MAX_WIDTH} px wide at its finest level; {width} px "
                f"at FinestScale {finest} is {width >> finest} (use dis_lean, or a larger scale)"
            )
        frames0, frames1 = [I0], [I1]
        if finest:  # OpenCV's DIS averages the frames down to its finest level at once
            size = (width >> finest, height >> finest)
            frames0 = [cv2.resize(I0, size, interpolation=cv2.INTER_AREA)]
            frames1 = [cv2.resize(I1, size, interpolation=cv2.INTER_AREA)]
        for _ in range(finest, coarsest):
            size = (frames0[-1].shape[1] // 2, frames0[-1].shape[0] // 2)
            frames0.append(cv2.resize(frames0[-1], size, interpolation=cv2.INTER_AREA))
            frames1.append(cv2.resize(frames1[-1], size, interpolation=cv2.INTER_AREA))
        Ux = Uy = U = None
        for k, (a, b) in enumerate(zip(frames0[::-1], frames1[::-1], strict=True)):
            h, w = a.shape
            if Ux is None:
                Ux, Uy = np.zeros((h, w), np.float32), np.zeros((h, w), np.float32)
            else:  # the coarser level's flow, at this level's pixels and scale (channel by
                # channel: a two-channel resize rounds differently)
                Ux = cv2.resize(Ux, (w, h)) * np.float32(2.0)
                Uy = cv2.resize(Uy, (w, h)) * np.float32(2.0)
            level = self._levels.get((h, w))
            if level is None:
                level = self._levels[(h, w)] = _Level(h, w, stride)
            level.load(a, b, stride)
            iterations = self._settings["GradientDescentIterations"]
            _search(
                level.P0,
                level.P1,
                level.GX,
                level.GY,
                h,
                w,
                Ux,
                Uy,
                level.active,
                stride,
                iterations,
                level.Sx,
                level.Sy,
            )
            if k == len(frames0) - 1:  # the finest level's flow, interleaved
                U = np.empty((h, w, 2), np.float32)
            _densify(level.P0, level.P1, h, w, level.active, stride, level.Sx, level.Sy, level.acc, Ux, Uy, U)
        if finest:
            U = cv2.resize(U, (width, height)) * np.float32(1 << finest)
        return U
