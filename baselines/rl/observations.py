"""Stable-Baselines3 agents on the DIJE tasks: observation sets, a features extractor for
float J maps, and the environment factory the training and evaluation commands share.

Observation sets (``OBS_SETS``), all scaled to about [-1, 1]:

- ``privileged``: the true p_self, the target, their difference and the arm's own state:
  what an RL agent with a perfect marker tracker would see (the sim's ground truth).
- ``dije``: what the DIJE wrapper gives: the tracked p_self_est, the target and their
  difference, the arm's own state, J_self (/ 400 px/rad) and log10 of its variance.
- ``dije_maps``: ``dije`` plus the dense Jacobian and the self label averaged over
  ``MAP_CELL`` px cells, a float16 image (2 Nj + 1 channels) for ``DIJEMapExtractor``.

The spaces are sized for SB3's default arguments: a 1e6-transition replay buffer of any set
stays within ~2 GB (``transition_bytes``; docs/rl.md has the table). The map's float16
storage halves the buffer, and SB3 treats a float box as a vector (its default extractor
flattens it, ``preprocess_obs`` casts it to float32); a uint8 [0, 255] box would be sent to
``NatureCNN``, which needs images of at least 36 x 36 and divides by 255.

The arm's own state is the joint angles, their last displacement (``joint_delta``) and the
servo lead (servo target minus angle), both in units of ``max_dq``: a position servo lags its
target by ~2 increments, so without the last two the observation is not Markov. They are the
robot's proprioception and its own commands (``obs["joint_target"]``), not privileged;
docs/rl.md has the measurement behind this choice.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

OBS_SETS = ("privileged", "dije", "dije_maps")
# px/rad: |J| of the wrist is 100-1000 here; dividing by this brings it to about 1.
J_SCALE = 400.0
# The wrapper samples J every MAP_STRIDE px; a map cell averages MAP_CELL x MAP_CELL px (a
# multiple of the stride, so every cell holds samples): 6 x 8 cells on the 320 x 240 camera.
# Sampled every 16 px (15 x 20, float32) the maps took SB3's default buffer to 21.9 GB;
# DIJEMapExtractor reduces a map to a few cells a side anyway.
MAP_STRIDE = 8
MAP_CELL = 40
MAP_DTYPE = np.float16
IMAGE_SHAPE = (240, 320)  # the tasks' default camera (height, width)
# The tasks' reward is -d / D per frame (d the pixel error, D the image diagonal) plus 1 within
# success_px. At weight 1 the distance term is ~0.01 a frame near the target, small beside the
# critics' noise; weight 10 halved the steps SAC needed on privileged Reach (docs/rl.md).
TASK_KWARGS: dict[str, Any] = {"distance_reward_weight": 10.0}
MAP_LIMIT = 5.0  # maps are clipped to +-5 after scaling: a few pixels carry huge noisy J
# The DIJE pipeline of the RL envs: DIS without refinement on a sparser patch grid, on 2 x 2
# cells: about a quarter of the reference's (dis, scale 1) DIJE cost a step, as many servo first
# targets, 0.02-0.04 more J error (docs/performance.md#the-working-resolution-and-the-lean-flow);
# searched only where the frames changed (dis_changed: dis_lean's flow in 0.72x its time,
# the estimator's and the servo's figures within the seeds' noise of dis_lean's,
# docs/performance.md#the-flow-where-the-frames-changed).
RL_FLOW = "dis_changed"
RL_SCALE = 2
# Without the guided flow's second DIS call: on 2 x 2 cells its effect on the estimator is not
# measured (the resolution table's `dije_half` is unguided, the bench cannot guide a coarser
# grid), at the camera's pixels it raised only full-speed babbling's IoU, by 0.01, and under
# the random actions an agent starts with it runs on 17 % of frames, ~0.5 ms a step on average
# (docs/performance.md#where-the-rl-envs-cost-stands).
# Without the source test either, but for dije_maps: on 2 x 2 cells it raises the self label's
# IoU (the servo's reaching 0.65 -> 0.75, docs/estimator.md#the-wake-behind-a-limb), which only
# dije_maps observes; the DIJE servo's figures on this pipeline were the same with it, and it
# costs ~0.2 ms a step (the flow stage 1.87 ms with it, 1.66 without, in two bench_env runs).
RL_FLOW_KWARGS: dict[str, Any] = {"guided": False, "source_test": False}
RL_MAPS_FLOW_KWARGS: dict[str, Any] = {"guided": False, "source_test": True}
# A leading edge's record carries its source's deficit, the estimator's earlier default: the
# present one was measured at the camera's pixels, not on 2 x 2 cells, and the
# RL envs' figures (their servo's, their speed) were measured with this rule
# (docs/estimator.md#the-last-strips-a-slowing-arm-covers).
RL_ESTIMATOR_KWARGS: dict[str, Any] = {"carry_deficit": True}


def rl_flow_kwargs(obs_set: str) -> dict[str, Any]:
    """The RL envs' flow arguments for ``obs_set``: ``RL_MAPS_FLOW_KWARGS`` for ``dije_maps``
    (it observes the self label), else ``RL_FLOW_KWARGS``."""
    return dict(RL_MAPS_FLOW_KWARGS if obs_set == "dije_maps" else RL_FLOW_KWARGS)


def _check_obs_set(obs_set: str) -> None:
    if obs_set not in OBS_SETS:
        raise ValueError(f"unknown obs set {obs_set!r}; valid: {', '.join(OBS_SETS)}")


def observation_space(
    obs_set: str, n_joints: int = 4, image_shape: tuple[int, int] = IMAGE_SHAPE
) -> spaces.Space:
    """The space of ``obs_set`` for a task with ``n_joints`` active joints and a camera of
    ``image_shape`` (height, width) px: a float32 vector, or for ``dije_maps`` a Dict of the
    vector and the float16 maps (2 Nj + 1, ceil(H / MAP_CELL), ceil(W / MAP_CELL))."""
    _check_obs_set(obs_set)
    size = 6 + 3 * n_joints + (3 * n_joints if obs_set != "privileged" else 0)
    vector = spaces.Box(-np.inf, np.inf, (size,), np.float32)
    if obs_set != "dije_maps":
        return vector
    cells = tuple(-(-n // MAP_CELL) for n in image_shape)
    maps = spaces.Box(-MAP_LIMIT, MAP_LIMIT, (2 * n_joints + 1, *cells), MAP_DTYPE)
    return spaces.Dict({"vector": vector, "maps": maps})


def transition_bytes(obs_set: str, n_joints: int = 4, image_shape: tuple[int, int] = IMAGE_SHAPE) -> int:
    """Bytes one transition of ``obs_set`` takes in SB3's replay buffer (``ReplayBuffer`` or
    ``DictReplayBuffer``, ``optimize_memory_usage`` off as by default): the observation and
    the next one, the float32 action, and float32 reward, done and timeout."""
    space = observation_space(obs_set, n_joints, image_shape)
    parts = space.spaces.values() if isinstance(space, spaces.Dict) else [space]
    obs = sum(int(np.prod(part.shape)) * part.dtype.itemsize for part in parts)
    return 2 * obs + 4 * n_joints + 3 * 4


def _normalise(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    return 2.0 * np.asarray(uv, np.float32) / np.array([width - 1, height - 1], np.float32) - 1.0


def _cell_means(grid: np.ndarray, pitch: int) -> np.ndarray:
    """Means of ``grid`` (rows, columns, ...), sampled every ``pitch`` px, over MAP_CELL px
    cells; a last partial cell averages what it holds."""
    for axis in (0, 1):
        cell = np.arange(grid.shape[axis]) * pitch // MAP_CELL
        starts = np.flatnonzero(np.diff(cell, prepend=-1))
        counts = np.diff(np.append(starts, grid.shape[axis])).astype(np.float32)
        shape = [1] * grid.ndim
        shape[axis] = -1
        grid = np.add.reduceat(grid, starts, axis=axis) / counts.reshape(shape)
    return grid


class RLObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Turns a DIJE task's (or ``DIJEWrapper``'s) Dict observation into one of ``OBS_SETS``,
    and adds ``info["is_success"]`` (the name SB3's success-rate logging reads) from
    ``info["success"]``.

    The privileged channel is explicit: the ``privileged`` set takes the true p_self from
    ``info["p_self"]``; the other sets use the observation alone.

    Args:
        env: the task, wrapped in ``DIJEWrapper`` for the ``dije`` sets (with ``stride`` a
            divisor of ``MAP_CELL`` for ``dije_maps``).
        obs_set: one of ``OBS_SETS``.
    """

    def __init__(self, env: gym.Env, obs_set: str) -> None:
        gym.Wrapper.__init__(self, env)
        # recorded in env.spec, so that gym.make(env.spec) rebuilds the stack
        gym.utils.RecordConstructorArgs.__init__(self, obs_set=obs_set)
        _check_obs_set(obs_set)
        space = env.observation_space
        if obs_set != "privileged" and "J_self" not in space.spaces:
            raise ValueError(f"obs set {obs_set!r} needs the env wrapped in DIJEWrapper")
        self.obs_set = obs_set
        self.height, self.width = space["image"].shape[:2]
        if obs_set == "dije_maps":
            self.stride = env.get_wrapper_attr("stride")
            if MAP_CELL % self.stride:
                raise ValueError(f"dije_maps needs a DIJEWrapper stride dividing {MAP_CELL} px")
        # The action scale: one increment is max_dq rad (a fixed property of the task's
        # action space, not a privileged value).
        self.max_dq = env.unwrapped.max_dq
        nj = space["joint_pos"].shape[0]
        self.observation_space = observation_space(obs_set, nj, (self.height, self.width))

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        return self.observation(obs, info), self._with_success(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.observation(obs, info), reward, terminated, truncated, self._with_success(info)

    @staticmethod
    def _with_success(info: dict) -> dict:
        return {**info, "is_success": info["success"]}

    def observation(self, obs: dict, info: dict) -> Any:
        """The observation set's value from the task's ``obs`` (and, for ``privileged``,
        its ``info``)."""
        w, h = self.width, self.height
        target = _normalise(obs["target"], w, h)
        if self.obs_set == "privileged":
            point = _normalise(info["p_self"], w, h)
            extra: list[np.ndarray] = []
        else:
            point = _normalise(obs["p_self_est"], w, h)
            extra = [
                np.asarray(obs["J_self"], np.float32).ravel() / J_SCALE,
                np.log10(np.asarray(obs["J_self_var"], np.float32) + 1.0) / 5.0,
            ]
        q = np.asarray(obs["joint_pos"], np.float32)
        motion = [  # in units of the largest increment: the arm's velocity and its servo lead
            np.asarray(obs["joint_delta"], np.float32) / self.max_dq,
            (np.asarray(obs["joint_target"], np.float32) - q) / self.max_dq,
        ]
        vector = np.concatenate([point, target, target - point, q, *motion, *extra]).astype(np.float32)
        if self.obs_set != "dije_maps":
            return vector
        J = np.asarray(obs["dense_jacobian"], np.float32)  # (h, w, 2, Nj) at the wrapper's stride
        J = _cell_means(J.reshape(*J.shape[:2], -1), self.stride) / J_SCALE
        label = _cell_means(np.asarray(obs["self_label"], np.float32)[..., None], 1)  # self fraction
        maps = np.concatenate([J, label], axis=2).transpose(2, 0, 1)
        return {"vector": vector, "maps": np.clip(maps, -MAP_LIMIT, MAP_LIMIT).astype(MAP_DTYPE)}


def wrap_rl_env(
    env: gym.Env,
    obs_set: str = "dije",
    flow: str = RL_FLOW,
    scale: int = RL_SCALE,
    flow_kwargs: dict[str, Any] | None = None,
) -> RLObservation:
    """A task from ``gym.make`` as ``obs_set``: ``DIJEWrapper`` (``flow`` its flow backend,
    ``scale`` its working resolution, ``flow_kwargs`` its flow's arguments,
    ``rl_flow_kwargs(obs_set)`` where None) for the ``dije`` sets, then ``RLObservation``. RL
    Zoo's ``env_wrapper`` (``ZOO_CONF``)."""
    import dije_gym

    _check_obs_set(obs_set)
    if obs_set != "privileged":
        env = dije_gym.DIJEWrapper(
            env,
            flow=flow,
            scale=scale,
            stride=MAP_STRIDE,
            include_dense=obs_set == "dije_maps",
            flow_kwargs=rl_flow_kwargs(obs_set) if flow_kwargs is None else flow_kwargs,
            estimator_kwargs=RL_ESTIMATOR_KWARGS,
        )
    return RLObservation(env, obs_set)


def make_rl_env(
    task: str = "reach",
    obs_set: str = "dije",
    distractor: str = "walk",
    flow: str = RL_FLOW,
    max_episode_steps: int = 200,
    task_kwargs: dict[str, Any] | None = None,
    scale: int = RL_SCALE,
    flow_kwargs: dict[str, Any] | None = None,
) -> gym.Env:
    """A task (``reach``, ``rake``, ``vacuum``) as an SB3 env: episodes of
    ``max_episode_steps`` frames, ``DIJEWrapper`` for the ``dije`` sets, the observation set,
    and ``info["is_success"]`` (SB3's success-rate logging) from the task."""
    from dije_gym.tasks import task_id

    _check_obs_set(obs_set)  # before an env (and its GL context) exists
    kwargs = {**TASK_KWARGS, **(task_kwargs or {})}
    env = gym.make(task_id(task), distractor=distractor, max_episode_steps=max_episode_steps, **kwargs)
    return wrap_rl_env(env, obs_set, flow, scale, flow_kwargs)


def map_extractor_class() -> type:
    """``DIJEMapExtractor`` (defined on first use: it imports torch)."""
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class DIJEMapExtractor(BaseFeaturesExtractor):
        """A small CNN over the float J + self-label map; its features and the vector part
        (``dije_maps``) go through one linear layer. Unlike SB3's ``NatureCNN`` it takes
        signed floats as they are (no /255) and is sized for the 6 x 8 maps of 40 px cells."""

        def __init__(self, observation_space: spaces.Dict, features_dim: int = 128) -> None:
            super().__init__(observation_space, features_dim)
            maps = observation_space["maps"]
            self.cnn = torch.nn.Sequential(
                torch.nn.Conv2d(maps.shape[0], 16, 3, padding=1),
                torch.nn.ReLU(),
                torch.nn.Conv2d(16, 32, 3, stride=2, padding=1),
                torch.nn.ReLU(),
                torch.nn.Flatten(),
            )
            with torch.no_grad():
                n_maps = self.cnn(torch.zeros((1, *maps.shape))).shape[1]
            vector_size = observation_space["vector"].shape[0]
            self.head = torch.nn.Sequential(
                torch.nn.Linear(n_maps + vector_size, features_dim), torch.nn.ReLU()
            )

        def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
            # SB3's preprocessing casts the float16 maps to float32; a direct caller may not.
            maps = self.cnn(observations["maps"].float())
            return self.head(torch.cat([maps, observations["vector"]], dim=1))

    return DIJEMapExtractor
