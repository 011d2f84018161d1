"""``DIJEWrapper``: the DIJE features as observations of any DIJE task.

Each step it computes the flow between the previous and the current camera frame, advances
the dense Jacobian estimator with that flow and the measured joint displacement, labels the
self pixels (Algorithms 1 and 2) and tracks the user's self point (``SelfPointTracker``).
Everything it adds is computed from what the task observes (image, joint_delta,
self_point): nothing privileged, so a real robot could run the same code.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from dije_gym.estimator import DenseJacobianEstimator
from dije_gym.flow import FLOW_BACKENDS, make_flow, to_grey
from dije_gym.resolution import check_scale, downsample_flow, downsample_image, grid_kwargs, upsample
from dije_gym.seeding import child_seed
from dije_gym.self_recognition import MotionGate, SelfRecognizer
from dije_gym.tracking import SelfPointTracker
from dije_gym.validation import check_bool, check_count

REQUIRED_KEYS = ("image", "joint_delta", "self_point")
# Observation bound of J (px/rad): |J| of a point 5 cm in front of a 320 px camera moving
# 1 m per rad is ~6e3; the bound is far beyond it, finite so that spaces check and normalise.
J_BOUND = 1e6


def _build(cls, argument: str, kwargs: dict | None, **fixed):
    """``cls(**fixed, **kwargs)`` with unknown keyword names reported as ValueError."""
    try:
        return cls(**fixed, **(kwargs or {}))
    except TypeError as err:
        raise ValueError(f"bad {argument} for {cls.__name__}: {err}") from None


# What a copy carries besides the env: the learnt state and the previous frame.
DIJE_STATE = (
    "estimator",
    "recognizer",
    "gate",
    "tracker",
    "_self_point",
    "_image",
    "_flow_now",
    "_labels",
    "_keep",
)


class DIJEWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs, EzPickle):
    """Adds the dense Jacobian, the self label and the tracked self point to observations.

    Added observation keys (H, W the image size, Nj the active joints):

    | Key | Shape | Dtype | Meaning | Unit |
    |-----|-------|-------|---------|------|
    | `dense_jacobian` (with `include_dense`) | (ceil(H/stride), ceil(W/stride), 2, Nj) | float32 | estimated J, every `stride`-th pixel (every `stride / scale`-th grid cell) | px/rad |
    | `self_label` (with `include_dense`) | (H, W) | uint8 | 1 where the pixel is labelled self | - |
    | `p_self_est` | (2,) | float32 | tracked self point (u, v), clipped to the image | px |
    | `J_self` | (2, Nj) | float32 | J interpolated at `p_self_est` (`tracker_kwargs={"fuse_jacobian": True}`: fused with the tracked point's own J) | px/rad |
    | `J_self_var` | (Nj,) | float32 | the estimator's variance p at `p_self_est` (fused: the fused J's column variances) | (px/rad)^2 |
    | `flow` (with `include_flow`) | (H, W, 2) | float32 | the flow used this step, 0 where it had none (NaN: `gt` off the valid pixels) | px/frame |

    J is clipped to +-1e6 px/rad in the observation (far beyond any real value) so that the
    spaces are finite.

    **Working resolution.** With ``scale`` s > 1 the flow, the estimator, the labels and the
    motion gate run on the camera image averaged over s x s cells (``dije_gym.resolution``):
    s^2 times fewer pixels, so about s^2 times cheaper. The observation stays in image pixels:
    J and J_self in image px/rad, J_self_var in (image px/rad)^2, ``self_label`` and ``flow``
    with each cell's value over its s x s pixels. The tracker keeps the full image for its
    appearance anchor, so p_self_est is not quantised to cells. ``estimator_kwargs`` and
    ``recognizer_kwargs`` are for the camera's pixels (``dije_gym.resolution.grid_kwargs``
    divides the filter's variances by s^2, which keeps its gains, and k-means samples the
    same share of the image); the state on ``wrapper.estimator`` is in grid pixels. What the
    coarser grid costs in J error, IoU and servo success is measured in docs/performance.md.

    ``info["tracker_accepted"]`` says whether the tracker used the observed flow this frame
    (False when it fell back to the prediction J dq).

    ``wrapper.self_label`` is the current frame's label on the working grid, with or without
    ``include_dense``: Algorithm 2 runs only on frames whose label is asked for (the
    observation's key, this property, the tracker's new keys), with the bits it would have
    had every frame (the clustering and the motion gate's averages advance every frame).

    Args:
        env: a DIJE task (observations with ``image``, ``joint_delta`` and ``self_point``).
        flow: ``"gt"`` (the env's exact flow) or one of ``dije_gym.flow.FLOW_BACKENDS``.
        flow_kwargs: more ``OpenCVFlow`` arguments (``still_test``, on by default; ``guided``,
            on by default for DIS: DIS also started from the estimator's predicted flow on fast
            frames, which the wrapper passes each step; ``refute_box``, on by default at
            ``scale=1``: the estimator, the labels and the gate get the refuted flow, the
            tracker the flow before the refute test; ``source_test``, on by default: the
            estimator gets the backend's ``unsourced`` mask each step; ``source_stayed``, its
            relative bound).
        transport: the estimator's transport mode (``DenseJacobianEstimator``).
        estimator_kwargs: more ``DenseJacobianEstimator`` arguments (q, r, p0, p_max, ...).
        recognizer_kwargs: ``SelfRecognizer`` arguments (its seed comes from the env's).
        tracker_kwargs: ``SelfPointTracker`` arguments.
        motion_gate: drop self labels where the estimator's prediction misses most of the
            flow (``MotionGate``); off, ``self_label`` is the paper's Algorithm 2 alone.
        gate_kwargs: ``MotionGate`` arguments.
        stride: keep every ``stride``-th row and column of ``dense_jacobian`` (for RL); a
            multiple of ``scale``; None: ``scale`` (every cell of the working grid).
        scale: the working resolution's cell size, px (1: the camera's pixels); it must
            divide the image's width and height.
        include_flow: add the ``flow`` key.
        include_dense: add the dense keys (``dense_jacobian``, ``self_label``); without them
            a step copies no image-sized array into the observation (the estimate and the
            labels are still computed: the tracker and J_self need them).
        keep_estimate: keep J, p and the clusters across episodes (a robot keeps what it
            learnt); ``reset(options={"keep_estimate": ...})`` overrides it per episode.
    """

    def __init__(
        self,
        env: gym.Env,
        flow: str = "dis",
        transport: str = "hybrid",
        estimator_kwargs: dict[str, Any] | None = None,
        recognizer_kwargs: dict[str, Any] | None = None,
        tracker_kwargs: dict[str, Any] | None = None,
        motion_gate: bool = True,
        gate_kwargs: dict[str, Any] | None = None,
        stride: int | None = None,
        include_flow: bool = False,
        keep_estimate: bool = False,
        include_dense: bool = True,
        scale: int = 1,
        flow_kwargs: dict[str, Any] | None = None,
    ) -> None:
        gym.Wrapper.__init__(self, env)
        gym.utils.RecordConstructorArgs.__init__(
            self,
            flow=flow,
            transport=transport,
            estimator_kwargs=estimator_kwargs,
            recognizer_kwargs=recognizer_kwargs,
            tracker_kwargs=tracker_kwargs,
            motion_gate=motion_gate,
            gate_kwargs=gate_kwargs,
            stride=stride,
            include_flow=include_flow,
            keep_estimate=keep_estimate,
            include_dense=include_dense,
            scale=scale,
            flow_kwargs=flow_kwargs,
        )
        EzPickle.__init__(
            self,
            env,
            flow,
            transport,
            estimator_kwargs,
            recognizer_kwargs,
            tracker_kwargs,
            motion_gate,
            gate_kwargs,
            stride,
            include_flow,
            keep_estimate,
            include_dense,
            scale,
            flow_kwargs,
        )
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or any(k not in space.spaces for k in REQUIRED_KEYS):
            raise ValueError(f"DIJEWrapper needs a Dict observation space with keys {list(REQUIRED_KEYS)}")
        if flow != "gt" and flow not in FLOW_BACKENDS:
            raise ValueError(f"unknown flow backend {flow!r}; valid: 'gt', {', '.join(FLOW_BACKENDS)}")
        self.height, self.width = space["image"].shape[:2]
        self.n_joints = space["joint_delta"].shape[0]
        self.scale = check_scale(scale, self.height, self.width)
        self.stride = self.scale if stride is None else check_count("stride", stride, "pixels")
        if self.stride % self.scale:
            raise ValueError(f"stride ({stride}) must be a multiple of scale ({scale})")
        grid_height, grid_width = self.height // self.scale, self.width // self.scale
        self.include_flow = check_bool("include_flow", include_flow)
        self.include_dense = check_bool("include_dense", include_dense)
        self.keep_estimate = check_bool("keep_estimate", keep_estimate)
        self.flow_name = flow
        self._flow = _build(
            make_flow,
            "flow_kwargs",
            flow_kwargs,
            name=flow,
            ground_truth=lambda: env.unwrapped.ground_truth(),
            scale=self.scale,
        )
        self.estimator = _build(
            DenseJacobianEstimator,
            "estimator_kwargs",
            grid_kwargs(DenseJacobianEstimator, estimator_kwargs, self.scale),
            height=grid_height,
            width=grid_width,
            n_joints=self.n_joints,
            transport=transport,
        )
        self.recognizer = _build(
            SelfRecognizer, "recognizer_kwargs", grid_kwargs(SelfRecognizer, recognizer_kwargs, self.scale)
        )
        if (
            self.recognizer.evaluation == "evidence"
            and self.recognizer.min_evidence > self.estimator.evidence_max
        ):
            raise ValueError(
                f"recognizer_kwargs min_evidence ({self.recognizer.min_evidence}) is above the estimator's "
                f"evidence_max ({self.estimator.evidence_max}): no pixel could be self; lower it or raise "
                "evidence_max"
            )
        self.gate = (
            _build(MotionGate, "gate_kwargs", gate_kwargs) if check_bool("motion_gate", motion_gate) else None
        )
        self.tracker = _build(
            SelfPointTracker,
            "tracker_kwargs",
            tracker_kwargs,
            width=self.width,
            height=self.height,
            scale=self.scale,
        )

        h, w, nj, s = self.height, self.width, self.n_joints, self.stride
        pixel_high = np.array([w - 1, h - 1], np.float32)
        added = {}
        if self.include_dense:
            added["dense_jacobian"] = spaces.Box(
                -J_BOUND, J_BOUND, (-(-h // s), -(-w // s), 2, nj), np.float32
            )
            added["self_label"] = spaces.Box(0, 1, (h, w), np.uint8)
        added |= {
            "p_self_est": spaces.Box(np.zeros(2, np.float32), pixel_high, dtype=np.float32),
            "J_self": spaces.Box(-J_BOUND, J_BOUND, (2, nj), np.float32),
            "J_self_var": spaces.Box(
                0.0, np.float32(self.estimator.p_max * self.scale**2), (nj,), np.float32
            ),
        }
        if self.include_flow:
            max_flow = np.float32(self.estimator.max_flow * self.scale)
            added["flow"] = spaces.Box(-max_flow, max_flow, (h, w, 2), np.float32)
        self.observation_space = spaces.Dict({**space.spaces, **added})
        self._image: np.ndarray | None = None
        self._labels = self._keep = None  # this frame's label, the gate's verdict (1: kept)

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        env_options = getattr(self.env.unwrapped, "reset_options", None)  # a DIJE task's
        unknown = [] if env_options is None else sorted(set(options) - {"keep_estimate", *env_options})
        if unknown:  # before the env resets: a bad call changes nothing
            valid = ["keep_estimate", *env_options]
            raise ValueError(f"unknown reset options {unknown}; valid options: {valid}")
        keep = check_bool("options['keep_estimate']", options.pop("keep_estimate", self.keep_estimate))
        obs, info = self.env.reset(seed=seed, options=options or None)
        if not keep:
            self.estimator.reset()
            self.recognizer.reset(seed=child_seed(self.env.unwrapped.np_random))
        grey = to_grey(obs["image"])  # once a frame, for the tracker and the flow
        self.tracker.reset(obs["self_point"], grey)
        self._self_point = np.array(obs["self_point"])
        self._image = downsample_image(grey, self.scale)
        self._flow_now = np.zeros((*self.estimator.J.shape[:2], 2), np.float32)
        self._labels = self._keep = None
        if self.gate is not None:
            self.gate.reset()
        info["tracker_accepted"] = False
        return self._augment(obs), info

    def step(self, action):
        if self._image is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        grey = to_grey(obs["image"])
        image = downsample_image(grey, self.scale)
        dq = obs["joint_delta"]
        guide = self.estimator.predict_flow(dq) if getattr(self._flow, "uses_prediction", False) else None
        flow = tracked = self._flow(self._image, image, guide)
        if self.flow_name == "gt":  # the exact flow comes at the camera's pixels
            flow = tracked = downsample_flow(flow, self.scale)
        else:
            tracked = self._flow.unrefuted
        redefined = not np.array_equal(obs["self_point"], self._self_point)
        s_pred, variance = self.tracker.predict(self.estimator.J, self.estimator.p, dq)
        self.estimator.step(flow, dq, getattr(self._flow, "unsourced", None))
        self.recognizer.advance(self.estimator.J, self.estimator.evidence)
        # The gate's averages follow every frame and its verdict is kept; Algorithm 2 runs only
        # where this frame's label is asked for (``self_label``): the RL envs' vector sets do
        # not observe it, and the tracker needs it only for some new keys.
        self._labels = None
        if self.gate is not None:
            self._keep = self.gate.advance(flow, self.estimator.innovation)
        if redefined:  # the user clicked a new self point: start there
            self.tracker.reset(obs["self_point"], grey)
            self._self_point = np.array(obs["self_point"])
        else:
            self.tracker.update(tracked, s_pred, variance, grey, lambda: self.self_label)
        self._image = image
        self._flow_now = flow
        info["tracker_accepted"] = self.tracker.accepted
        return self._augment(obs), reward, terminated, truncated, info

    def _augment(self, obs: dict) -> dict:
        est, point, s, tracker = self.estimator, self.tracker.point, self.scale, self.tracker
        box = self.observation_space["p_self_est"]
        out = dict(obs)
        if self.include_dense:
            step = self.stride // s
            J = est.J[::step, ::step]
            out["dense_jacobian"] = np.clip(J if s == 1 else J * np.float32(s), -J_BOUND, J_BOUND)
            out["self_label"] = upsample(self.self_label, s)
        out["p_self_est"] = np.clip(point, box.low, box.high).astype(np.float32)
        J_self, J_self_var = tracker.jacobian(est.J, est.p)
        out["J_self"] = np.clip(J_self, -J_BOUND, J_BOUND).astype(np.float32)
        out["J_self_var"] = np.clip(J_self_var, 0.0, est.p_max * s**2).astype(np.float32)
        if self.include_flow:
            limit = est.max_flow
            flow = np.clip(np.nan_to_num(self._flow_now, nan=0.0), -limit, limit)
            out["flow"] = upsample(flow * np.float32(s), s).astype(np.float32, copy=False)
        return out

    @property
    def self_label(self) -> np.ndarray:
        """(H, W) uint8 self label of the current frame on the working grid (1 = self):
        Algorithm 2 with the latest clustering, less what the motion gate rejected; computed
        on first use each frame."""
        if self._labels is None:
            label = self.recognizer.assign(self.estimator.J, self.estimator.evidence)
            self._labels = label if self._keep is None else label & self._keep
        return self._labels

    def close(self) -> None:
        self.recognizer.join()
        super().close()

    # -- copies ----------------------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        """The constructor's arguments (the env with its own state) and the DIJE state, so
        that ``copy.deepcopy`` and pickling give a wrapper that steps like this one."""
        self.recognizer.join()
        state = EzPickle.__getstate__(self)
        state["dije"] = {name: getattr(self, name) for name in DIJE_STATE if hasattr(self, name)}
        return state

    def __setstate__(self, d: dict[str, Any]) -> None:
        EzPickle.__setstate__(self, d)
        vars(self).update(d.get("dije", {}))
