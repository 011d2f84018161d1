"""Dense optical flow backends, all in the convention of docs/conventions.md.

``flow[v, u]`` is defined at the pixels of the *current* frame k: the displacement of the
surface point seen at (u, v) since frame k-1 (it was at (u, v) - flow[v, u]), the paper's
x_i - u_{k,i}. OpenCV's ``calc(prev, next)`` gives flow at prev's pixels pointing forward, so
the backends compute ``calc(current, previous)`` and negate it.

Backends take RGB (or grey) uint8 images and return (H, W, 2) float32 px:

- ``farneback``: Gunnar Farneback's method as the paper used it (OpenCV's defaults of the
  Python tutorials: pyramid 0.5, 3 levels, window 15, 3 iterations, poly_n 5, sigma 1.2).
- ``dis_ultrafast``, ``dis_fast``, ``dis_medium`` (alias ``dis``): OpenCV's DIS presets.
- ``dis_lean``: DIS medium's pyramid (finest level half the image's resolution) with 8 px
  patches every 5 px, 12 gradient-descent iterations a patch and no variational refinement,
  the larger part of medium's time. On the estimator benchmark's motions it costs 0.00-0.03 in
  median J error and 0.00-0.03 in IoU against medium (docs/bench_estimator_resolution.md), where
  ``dis_fast`` and ``dis_ultrafast``, which stop a pyramid level higher, double the J error.
  Patches every 5 px instead of medium's 4 and 12 iterations instead of 25 changed J error and
  IoU by 0.01 or less on held-out seeds (docs/bench_dis_lean*.md); every 6 px cost 0.02-0.03
  of IoU on sines and full-speed babbling (docs/performance.md).
- ``dis_changed``: ``dis_lean``'s DIS searched only on the patches whose pixels changed
  between the frames (``dije_gym.changed_dis``; the others get the zero flow, which the still
  test gives them anyway): the same end-point errors in 0.72x the time on the RL grid with
  the still test, the DIS call alone in about 0.6x (docs/performance.md). Its guided run is
  OpenCV's DIS with the same settings.
- ground truth: ``GroundTruthFlow`` wraps any callable returning the exact flow (the envs'
  ``ground_truth().flow``); pixels it marks invalid are NaN, which the estimator skips.

**The still test** (``still_test``, on by default for the OpenCV backends): where the frames
do not differ, nothing visible moved. Per pixel, over a ``STILL_BOX`` window, the residual of
the zero flow |I_k - I_{k-1}| is compared with the flow's |I_k(x) - I_{k-1}(x - u)|, and the
flow is set to 0 where the zero flow explains the frames at least as well, and wherever the
pixel's 3 x 3 neighbourhood is exactly unchanged (beside a limb the window holds the limb's
change, which can outweigh the background's; a real camera's noise leaves that rule to the
window). DIS's patches and densification spread a moving limb's motion over the static
background beside it, which then gets an arm-like J with positive evidence, and a self label
that stays wherever the arm stopped. (The strip a limb uncovers in a frame did change, and
keeps its flow.) A
flat-coloured surface's interior does not change either when it moves: it gets no flow,
which is one reason the tools get a texture (docs/tools.md).

**The refute test** (``refute_box``, on by default at the camera's pixels): beside a limb the
window holds the limb's change, so DIS's flow smeared onto a person swaying next to the arm
survives the still test, the estimator learns the arm's motion there and labels the person
self. Given the estimator's predicted flow J dq, the flow is also zeroed where, over a
``refute_box`` window, the zero flow explains the frames at least as well as the flow and
strictly better than the prediction: the pixel's own J claims a motion the frames refute. A
pixel whose J is still 0 ties with the zero flow and keeps its flow, so a limb's motion is
learnt first. A thin rod's J, learnt from DIS's blended flow, also predicts the rod worse than
no motion explains it, so the rod's flow is refuted too. The test judges what a pixel's J
claims, so it is for the estimator's input: the flow before it stays on
``OpenCVFlow.unrefuted``, which ``DIJEWrapper`` gives the self-point tracker (the tracker
judges the flow at its point against its own J). Refuting the tracker's flow too cost the
generated tools 5 first targets of 120; with the tracker on the flow before the test, 1
(docs/estimator.md#what-limits-it). ``refute_box=0`` is the former flow (without the test).

**The source test** (``source_test``, on by default with the still test, at every ``scale``):
where a limb moves off the background, DIS fills the strip it uncovers with the limb's motion.
The strip changed (the limb left it), so the still and refute tests keep that flow, and the
estimator carries the limb's J and record along it into the next strip, frame after frame: a
wake of the limb's J follows it over the floor, and what it leaves behind keeps a positive
record and the self label where the arm stops (docs/estimator.md#the-wake-behind-a-limb). A
flow of at least ``SOURCE_MIN_PX`` points at a source; where the content there did not change
between the frames (the mean of |I_k - I_{k-1}| over a ``SOURCE_BOX`` window, sampled at x - u,
at most ``SOURCE_STILL`` grey levels) although its texture would have shown the motion (by
``SOURCE_TEXTURE`` levels or more), it is still there, so the content now at the pixel cannot
have come from it. At the camera's pixels a relative bound (``source_stayed``, default
``SOURCE_STAYED``) also counts a source as stayed where its change is below that share of the
flow's own warp residual |I_k(x) - I_{k-1}(x - u)| over the window: a seated person who sways
behind the arm changes a little everywhere, above the absolute bound, yet less than the limb's
smeared flow leaves unexplained at the wake; on seeds 400-404 it lowered the seated person's
leak on seven of eight motion families (under one joint at a time 0.07 to 0.03) and left the J
error unchanged (docs/estimator.md#a-person-behind-the-arm). ``OpenCVFlow.unsourced`` marks
those pixels, and the estimator ends their step without a positive record
(``DenseJacobianEstimator.step(unsourced=...)``); the flow itself is kept. A limb's own pixels
come from content that moved, so they pass; a still pixel (flow 0) is not judged.
``source_test=False`` is the former flow. On 2 x 2 cells (the RL envs' grid, its window then
one cell) it raised the self IoU on eight motion families, the servo's reaching from 0.65 to
0.75 (docs/bench_estimator_half_source.md); until then it ran at the camera's pixels only.

**The guided flow** (``guided``, on by default for the DIS backends): DIS medium follows a
thin limb up to ~20 px a frame at 320 x 240; beyond, its coarsest pyramid level loses the limb
among the background's patches and reports it still. Given the estimator's predicted flow
J dq, a DIS backend whose prediction exceeds ``GUIDE_PX`` somewhere runs DIS again started
from it, and keeps per pixel the flow whose warp explains the frames better (the still test's
windowed residual), so a wrong prediction wins only where it fits the images better.

``scale`` (``DIJEWrapper``'s working resolution) says the frames come averaged over s x s
cells: the DIS backends then stop log2(s) pyramid levels lower, so that they search on the
same grid as on the camera's frames (the quarter-resolution search that DIS medium does on
a half-resolution frame doubles the estimator's J error).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable

import cv2
import numpy as np

from dije_gym.validation import check_count, check_number

# The still test's window, px of the camera's frame. Beside a limb a 7 x 7 window holds part of
# the limb's change, which keeps DIS's smeared flow on a band of a person next to the arm; 3 x 3
# halves that share but zeroes the flow on a thin tool's weakly textured parts, which costs the
# rake's self label 0.07 IoU (docs/estimator.md#what-limits-it).
STILL_BOX = 7
# Predicted motion, px a frame of the camera's frame, above which a guided backend also runs DIS
# from the prediction. DIS medium follows a limb on its own up to ~20 px a frame at 320 x 240 (on
# 2 x 2 cells too, since ``scale`` lowers its pyramid); the second run costs a DIS call, so
# slower frames skip it.
GUIDE_PX = 8.0
# The refute test's window, px of the camera's frame: on by default on the camera's pixels with
# the still test; on a coarser working grid (``scale`` > 1) it is off unless asked for, since
# it was measured at the camera's pixels only (docs/estimator.md#what-limits-it).
REFUTE_BOX = 3
# The source test (module doc): a flow of at least SOURCE_MIN_PX px a frame whose source x - u
# changed by at most SOURCE_STILL grey levels, averaged over SOURCE_BOX x SOURCE_BOX px of the
# camera's frame, where its texture would have changed by SOURCE_TEXTURE or more had it moved,
# marks its pixel unsourced. The renderer's still background changes by 0; 5 took the label
# from a decelerating arm. A weakly textured tool moving a pixel changes by ~1-2 levels too; the
# texture bound spares it: on the servo's wakes the moved texture would have shown a median
# 27-41 levels, on the tool and arm pixels the test marked without it 1.7-2.9
# (docs/estimator.md#the-wake-behind-a-limb).
SOURCE_MIN_PX = 0.5
SOURCE_STILL = 2.0
SOURCE_TEXTURE = 8.0
SOURCE_BOX = 3
# The source test's relative bound at the camera's pixels (``OpenCVFlow.source_stayed``): the
# source stayed where its own change is below this times the flow's warp residual at the pixel.
# 1 removed most of a seated person's wake behind the arm; 2 took the arm's own pixels too
# (docs/estimator.md#a-person-behind-the-arm). Not measured on coarser grids, so off there.
SOURCE_STAYED = 1.0
FLOW_BACKENDS = ("farneback", "dis_ultrafast", "dis_fast", "dis_medium", "dis", "dis_lean", "dis_changed")
_DIS_PRESETS = {
    "dis_ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "dis_fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "dis_medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
    "dis": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
    "dis_lean": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
    "dis_changed": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}
DIS_BACKENDS = tuple(_DIS_PRESETS)
_LEAN = {
    "VariationalRefinementIterations": 0,
    "PatchSize": 8,
    "PatchStride": 5,
    "GradientDescentIterations": 12,
}
_DIS_SETTINGS = {"dis_lean": _LEAN, "dis_changed": _LEAN}
# The DIS parameters ``dis_settings`` may set (OpenCV's setters, without "set"): type, least value.
DIS_SETTING_TYPES: dict[str, tuple[type, float]] = {
    "FinestScale": (int, 0),
    "PatchSize": (int, 2),
    "PatchStride": (int, 1),
    "GradientDescentIterations": (int, 1),
    "VariationalRefinementIterations": (int, 0),
    "VariationalRefinementAlpha": (float, 0.0),
    "VariationalRefinementDelta": (float, 0.0),
    "VariationalRefinementGamma": (float, 0.0),
    "UseMeanNormalization": (bool, 0),
    "UseSpatialPropagation": (bool, 0),
}


def to_grey(image: np.ndarray) -> np.ndarray:
    """uint8 (H, W) grey from RGB or grey uint8; ValueError otherwise."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"images must be uint8, got {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.ndim == 2:
        return image
    raise ValueError(f"images must be (H, W, 3) RGB or (H, W) grey, got shape {image.shape}")


def check_dis_settings(settings: dict | None) -> dict:
    """``dis_settings`` checked: names of ``DIS_SETTING_TYPES`` with values of their type and
    range (OpenCV would fail only at the first frame); ValueError naming the valid choices."""
    settings = dict(settings or {})
    for name, value in settings.items():
        if name not in DIS_SETTING_TYPES:
            raise ValueError(f"unknown DIS setting {name!r}; valid: {', '.join(DIS_SETTING_TYPES)}")
        kind, low = DIS_SETTING_TYPES[name]
        if kind is bool:
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"DIS setting {name} must be true or false, got {value!r}")
            continue
        number = numbers.Real if kind is float else numbers.Integral
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, number) or not low <= value < np.inf:
            what = "a number" if kind is float else "an integer"
            raise ValueError(f"DIS setting {name} must be {what} >= {low:g}, got {value!r}")
    return settings


class OpenCVFlow:
    """Farneback or DIS flow from OpenCV, in the current frame's pixels (see module doc);
    ``scale``: the frames are the camera's averaged over s x s cells; ``still_test``: zero
    the flow where the zero flow explains the frames at least as well; ``dis_settings``: DIS
    parameters over the backend's own (``{"PatchStride": 6}``; ``DIS_SETTING_TYPES``;
    ``FinestScale`` counts the camera's pyramid levels, as ``scale`` leaves it); ``still_box``:
    the still test's window, odd, px of the camera's frame; ``guided`` (on for the DIS backends
    unless False; True for another is an error): where the caller's predicted flow moves more
    than ``guide_px`` px of the camera's frame somewhere, DIS also runs started from it, and
    each pixel keeps the flow of the two that explains the frames better (the same windowed
    residual as the still test's). A call without a prediction gives the unguided flow. At ~20
    px a frame DIS's coarsest level loses a thin limb and reports it still; started from the
    prediction it follows it (docs/estimator.md#a-limb-faster-than-the-flow). ``refute_box``:
    the refute test's window, odd, px of the camera's frame (None: ``REFUTE_BOX`` at the
    camera's pixels with the still test, else 0; 0: off; it needs the still test and a
    prediction, which a call without one skips). ``unrefuted``: the last call's flow before
    the refute test (the returned array itself where the test did not run). ``source_test``
    (None: on with the still test; it needs the still test):
    ``unsourced``, the last call's (H, W) bool mask of pixels whose flow comes from content
    that stayed where it was (None while the test is off). ``source_stayed``: the source test's
    relative bound (None: ``SOURCE_STAYED`` at the camera's pixels, else 0; 0: off), a share:
    content that moved a little where it was (a swaying person) changes by more than
    ``SOURCE_STILL``, yet it stayed if its change there is below ``source_stayed`` times what
    the flow's warp leaves unexplained at the pixel (|I_k(x) - I_{k-1}(x - u)| over the same
    window): the flow claims content from a source whose own staying explains it better."""

    def __init__(
        self,
        name: str = "dis_medium",
        scale: int = 1,
        still_test: bool = True,
        dis_settings: dict | None = None,
        still_box: int = STILL_BOX,
        guided: bool | None = None,
        guide_px: float = GUIDE_PX,
        refute_box: int | None = None,
        source_test: bool | None = None,
        source_stayed: float | None = None,
    ) -> None:
        if name not in FLOW_BACKENDS:
            raise ValueError(f"unknown flow backend {name!r}; valid: {', '.join(FLOW_BACKENDS)} or 'gt'")
        settings = check_dis_settings(dis_settings)
        if settings and name not in DIS_BACKENDS:
            raise ValueError(
                f"dis_settings apply to the DIS backends ({', '.join(DIS_BACKENDS)}), not {name!r}"
            )
        if check_count("still_box", still_box, "pixels") % 2 == 0:
            raise ValueError(f"still_box must be an odd number of pixels, got {still_box!r}")
        if guided and name not in DIS_BACKENDS:
            raise ValueError(f"guided flow needs a DIS backend ({', '.join(DIS_BACKENDS)}), not {name!r}")
        if refute_box is None:
            refute_box = REFUTE_BOX if still_test and int(scale) == 1 else 0
        if refute_box and check_count("refute_box", refute_box, "pixels") % 2 == 0:
            raise ValueError(f"refute_box must be 0 (off) or an odd number of pixels, got {refute_box!r}")
        if refute_box and not still_test:
            raise ValueError("refute_box needs the still test (still_test=True)")
        if source_test is None:
            source_test = still_test
        if source_test and not still_test:
            raise ValueError("source_test needs the still test (still_test=True)")
        self.name = name
        self.still_test = bool(still_test)
        self.refute_box = int(refute_box)
        self.source_test = bool(source_test)
        if source_stayed is None:
            source_stayed = SOURCE_STAYED if int(scale) == 1 else 0.0
        self.source_stayed = check_number("source_stayed", source_stayed, "share", allow_low=True)
        self._source_box = max(SOURCE_BOX // int(scale), 1) | 1
        self.unsourced: np.ndarray | None = None
        self._refute = max(self.refute_box // int(scale), 1) | 1 if refute_box else 0
        self.still_box = int(still_box)
        self.guided = name in DIS_BACKENDS if guided is None else bool(guided)
        self.guide_px = check_number("guide_px", guide_px, "px a frame", allow_low=True)
        self._guide = self.guide_px / int(scale)  # in the frames' own pixels, as the prediction
        self._box = max(self.still_box // int(scale), 1) | 1  # odd, in the frames' own pixels
        self._pixels: np.ndarray | None = None
        self.unrefuted: np.ndarray | None = None
        self._dis = None
        if name == "dis_changed":
            from dije_gym.changed_dis import ChangedDIS  # numba, for this backend only

            self._dis = ChangedDIS()
        elif name in DIS_BACKENDS:
            self._dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[name])
        if self._dis is not None:
            for setting, value in {**_DIS_SETTINGS.get(name, {}), **settings}.items():
                getattr(self._dis, f"set{setting}")(value)
            if self._dis.getPatchStride() > self._dis.getPatchSize():
                raise ValueError(
                    f"DIS PatchStride ({self._dis.getPatchStride()}) must not exceed PatchSize "
                    f"({self._dis.getPatchSize()}) for {name!r}"
                )
            levels = int(scale).bit_length() - 1  # pyramid levels the averaging already did
            self._dis.setFinestScale(max(self._dis.getFinestScale() - levels, 0))
        # The guided run has a DIS of its own: after a call with an initial flow, OpenCV's DIS
        # does not give the same flow for a call without one.
        self._guided_dis = None
        if self.guided:
            self._guided_dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[name])
            for setting in DIS_SETTING_TYPES:
                getattr(self._guided_dis, f"set{setting}")(getattr(self._dis, f"get{setting}")())

    def __call__(
        self, previous: np.ndarray, current: np.ndarray, predicted: np.ndarray | None = None
    ) -> np.ndarray:
        """The flow from ``previous`` to ``current``; ``predicted`` (H, W, 2) px, the flow the
        estimator expects (``DenseJacobianEstimator.predict_flow``), guides a ``guided`` backend
        and is ignored otherwise."""
        prev_grey, grey = to_grey(previous), to_grey(current)
        if prev_grey.shape != grey.shape:
            raise ValueError(f"frames differ in shape: {prev_grey.shape} and {grey.shape}")
        if min(grey.shape) == 0:
            raise ValueError(f"frames must hold pixels, got shape {grey.shape}")
        if self._dis is not None:
            try:
                backward = self._dis.calc(grey, prev_grey, None)
            except cv2.error as err:  # OpenCV's assertion, for frames too small for its pyramid
                reason = err.msg.strip().splitlines()[-1] if err.msg else str(err)
                raise ValueError(
                    f"{self.name} cannot compute flow on {grey.shape[1]}x{grey.shape[0]} frames: {reason}"
                ) from None
        else:
            backward = cv2.calcOpticalFlowFarneback(grey, prev_grey, None, 0.5, 3, 15, 3, 5, 1.2, 0)
        flow = np.negative(backward, out=backward).astype(np.float32, copy=False)
        if predicted is not None and self.uses_prediction:
            predicted = np.asarray(predicted, np.float32)
            if predicted.shape != flow.shape or not np.all(np.isfinite(predicted)):
                raise ValueError(
                    f"predicted flow must be finite of shape {flow.shape}, got shape {predicted.shape}"
                )
        if self.guided and predicted is not None:
            if np.abs(predicted).max(initial=0.0) > self._guide:
                guided = self._guided_dis.calc(grey, prev_grey, np.negative(predicted))
                np.negative(guided, out=guided)
                better = self._residual(prev_grey, grey, guided) < self._residual(prev_grey, grey, flow)
                flow.view(np.complex64)[..., 0][better] = guided.view(np.complex64)[..., 0][better]
        self.unrefuted = flow
        if self.still_test:
            # Through a complex view, one (H, W) boolean assignment zeroes both components of a
            # pixel: several times cheaper than flow[mask] = 0 broadcast over (H, W, 2).
            still, refuted, change, moved = self._still(
                prev_grey, grey, flow, predicted if self.refute_box else None
            )
            flow.view(np.complex64)[..., 0][still] = 0.0
            if refuted is not None:
                self.unrefuted = flow.copy()
                flow.view(np.complex64)[..., 0][refuted] = 0.0
            if self.source_test:
                # The warp residual of the flow after the tests, without a second remap: where a
                # test zeroed the flow, the warp is the frames' own difference.
                zeroed = still if refuted is None else still | refuted
                moved[zeroed] = change[zeroed]
                self.unsourced = unsourced(
                    prev_grey, grey, flow, self._source_box, self._grid(grey.shape), self.source_stayed, moved
                )
        return flow

    @property
    def uses_prediction(self) -> bool:
        """Whether a call should pass the estimator's predicted flow (guided or refute test)."""
        return bool(self.guided or self.refute_box)

    def _grid(self, shape: tuple[int, int]) -> np.ndarray:
        """``pixel_grid(shape)``, kept between calls."""
        if self._pixels is None or self._pixels.shape[:2] != shape:
            self._pixels = pixel_grid(shape)
        return self._pixels

    def _warped_difference(self, prev_grey: np.ndarray, grey: np.ndarray, flow: np.ndarray) -> np.ndarray:
        """(H, W) uint8: |I_k(x) - I_{k-1}(x - u)|."""
        return cv2.absdiff(grey, _at_source(prev_grey, self._grid(grey.shape) - flow))

    def _residual(self, prev_grey: np.ndarray, grey: np.ndarray, flow: np.ndarray) -> np.ndarray:
        """(H, W) float32: |I_k(x) - I_{k-1}(x - u)| averaged over the still test's box."""
        return _box(self._warped_difference(prev_grey, grey, flow), self._box)

    def _still(
        self, prev_grey: np.ndarray, grey: np.ndarray, flow: np.ndarray, predicted: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
        """(H, W) bool: where |I_k - I_{k-1}| is at most |I_k(x) - I_{k-1}(x - u)|, both
        averaged over the box; with ``predicted``, (H, W) bool where over the refute box it
        is at most the flow's and below the predicted flow's (None without); and the two
        (H, W) uint8 differences themselves, unaveraged."""
        change = cv2.absdiff(grey, prev_grey)
        moved = self._warped_difference(prev_grey, grey, flow)
        still = _box(change, self._box) <= _box(moved, self._box)
        # A pixel whose 3 x 3 neighbourhood is exactly unchanged did not move, whatever the box
        # beside a limb says.
        still |= cv2.dilate(change, np.ones((3, 3), np.uint8)) == 0
        if predicted is None:
            return still, None, change, moved
        box = self._refute
        zero = _box(change, box)
        claimed = _box(self._warped_difference(prev_grey, grey, predicted), box)
        return still, (zero < claimed) & (zero <= _box(moved, box)), change, moved


def pixel_grid(shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 2) float32: the (column, row) coordinates of every pixel of an image of ``shape``."""
    rows, cols = np.indices(shape, dtype=np.float32)
    return np.stack([cols, rows], axis=-1)


def _at_source(image: np.ndarray, source: np.ndarray) -> np.ndarray:
    """``image`` sampled (bilinear, edges replicated) at ``source`` (H, W, 2), every pixel's
    x - u (``pixel_grid`` less the flow): one two-channel map, which OpenCV remaps with the
    bits of the two one-channel maps in about 0.6 times their time."""
    return cv2.remap(image, source, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def unsourced(
    prev_grey: np.ndarray,
    grey: np.ndarray,
    flow: np.ndarray,
    box: int = SOURCE_BOX,
    grid: np.ndarray | None = None,
    stayed: float = 0.0,
    warped: np.ndarray | None = None,
) -> np.ndarray:
    """(H, W) bool, the source test (module doc): a flow u of at least ``SOURCE_MIN_PX`` px
    whose source x - u kept its content: there, averaged over ``box`` x ``box``, |I_k - I_{k-1}|
    is at most ``SOURCE_STILL`` grey levels, or with ``stayed`` > 0 below ``stayed`` times
    |I_k(x) - I_{k-1}(x - u)| over the same window at the pixel, where its texture, had it
    moved by u, would have changed by |grad I_{k-1}| |u| >= ``SOURCE_TEXTURE`` (grad I by
    3 x 3 Sobel / 8, in grey levels a px). ``warped``: |I_k(x) - I_{k-1}(x - u)| (H, W) uint8
    where the caller has it (computed here where None)."""
    source = (pixel_grid(grey.shape) if grid is None else grid) - flow
    change = _box(cv2.absdiff(grey, prev_grey), box)
    gradient = _box(
        cv2.magnitude(cv2.Sobel(prev_grey, cv2.CV_32F, 1, 0), cv2.Sobel(prev_grey, cv2.CV_32F, 0, 1)), box
    )
    speed = cv2.magnitude(flow[..., 0], flow[..., 1])
    # Sobel's 3 x 3 kernel weighs a unit step 8 times: / 8 gives grey levels a px.
    texture = _at_source(gradient, source) * speed * np.float32(1 / 8)
    changed = _at_source(change, source)
    kept = changed <= np.float32(SOURCE_STILL)
    if stayed > 0:
        if warped is None:
            warped = cv2.absdiff(grey, _at_source(prev_grey, source))
        kept |= changed < np.float32(stayed) * _box(warped, box)
    return (speed >= np.float32(SOURCE_MIN_PX)) & kept & (texture >= np.float32(SOURCE_TEXTURE))


def _box(image: np.ndarray, size: int) -> np.ndarray:
    """float32 mean of ``image`` over a size x size window (OpenCV's default border)."""
    return cv2.boxFilter(image, cv2.CV_32F, (size, size))


class GroundTruthFlow:
    """Exact flow from a callable (e.g. ``lambda: env.unwrapped.ground_truth()``); NaN where the
    ground truth has no valid flow (occluded, entering the view), so the estimator skips it."""

    name = "gt"

    def __init__(self, ground_truth: Callable[[], object]) -> None:
        self._ground_truth = ground_truth

    def __call__(
        self,
        previous: np.ndarray | None = None,
        current: np.ndarray | None = None,
        predicted: np.ndarray | None = None,
    ) -> np.ndarray:
        gt = self._ground_truth()
        flow = gt.flow.copy()
        flow[~gt.flow_valid] = np.nan
        return flow


def make_flow(
    name: str,
    ground_truth: Callable[[], object] | None = None,
    scale: int = 1,
    still_test: bool = True,
    dis_settings: dict | None = None,
    still_box: int = STILL_BOX,
    guided: bool | None = None,
    refute_box: int | None = None,
    source_test: bool | None = None,
    source_stayed: float | None = None,
):
    """A flow backend by name: one of ``FLOW_BACKENDS`` or ``"gt"`` (needs ``ground_truth``;
    it gives the camera's pixels whatever ``scale``, and takes no still test and no
    ``dis_settings``)."""
    if name == "gt":
        if ground_truth is None:
            raise ValueError("the 'gt' flow backend needs a ground_truth callable")
        if dis_settings or guided or refute_box or source_test or source_stayed is not None:
            raise ValueError(
                "dis_settings, guided, refute_box, source_test and source_stayed apply to the OpenCV "
                "backends, not to 'gt'"
            )
        return GroundTruthFlow(ground_truth)
    return OpenCVFlow(
        name,
        scale,
        still_test,
        dis_settings,
        still_box,
        guided,
        refute_box=refute_box,
        source_test=source_test,
        source_stayed=source_stayed,
    )
