"""Stable-Baselines3 agents on the DIJE tasks: observation sets, a features extractor for
float J maps, and the environment factory the training and evaluation commands share.

Observation sets (``OBS_SETS``), all scaled to about [-1, 1]:

- ``privileged``: the true p_self, the target, their difference and the arm's own state:
  what an RL agent with a perfect marker tracker would see (the sim's ground truth).
- ``dije``: what the DIJE wrapper gives: the tracked p_self_est, the target and their
  difference, the arm's own state, J_self (/ 400 px/rad) and log10 of its variance.
- ``dije_maps``: ``dije`` plus the dense Jacobian and the self label downsampled
  (``MAP_STRIDE``) as a float image (2 Nj + 1 channels) for ``DIJEMapExtractor``: SB3's
  image extractor expects uint8 pixels in [0, 255], J is a signed float.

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
MAP_STRIDE = 16
# The tasks' reward is -d / D per frame (d the pixel error, D the image diagonal) plus 1 within
# success_px. At weight 1 the distance term is ~0.01 a frame near the target, small beside the
# critics' noise; weight 10 halved the steps SAC needed on privileged Reach (docs/rl.md).
TASK_KWARGS: dict[str, Any] = {"distance_reward_weight": 10.0}
MAP_LIMIT = 5.0  # maps are clipped to +-5 after scaling: a few pixels carry huge noisy J


def _normalise(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    return 2.0 * np.asarray(uv, np.float32) / np.array([width - 1, height - 1], np.float32) - 1.0


class RLObservation(gym.Wrapper):
    """Turns a DIJE task's (or ``DIJEWrapper``'s) Dict observation into one of ``OBS_SETS``,
    and adds ``info["is_success"]`` (the name SB3's success-rate logging reads) from
    ``info["success"]``.

    The privileged channel is explicit: the ``privileged`` set takes the true p_self from
    ``info["p_self"]``; the other sets use the observation alone.

    Args:
        env: the task, wrapped in ``DIJEWrapper`` for the ``dije`` sets.
        obs_set: one of ``OBS_SETS``.
    """

    def __init__(self, env: gym.Env, obs_set: str) -> None:
        super().__init__(env)
        if obs_set not in OBS_SETS:
            raise ValueError(f"unknown obs set {obs_set!r}; valid: {', '.join(OBS_SETS)}")
        space = env.observation_space
        if obs_set != "privileged" and "J_self" not in space.spaces:
            raise ValueError(f"obs set {obs_set!r} needs the env wrapped in DIJEWrapper")
        self.obs_set = obs_set
        self.width, self.height = space["image"].shape[1], space["image"].shape[0]
        nj = space["joint_pos"].shape[0]
        # The action scale: one increment is max_dq rad (a fixed property of the task's
        # action space, not a privileged value).
        self.max_dq = env.unwrapped.max_dq
        size = 6 + 3 * nj + (3 * nj if obs_set != "privileged" else 0)
        vector = spaces.Box(-np.inf, np.inf, (size,), np.float32)
        if obs_set == "dije_maps":
            h, w = space["dense_jacobian"].shape[:2]
            maps = spaces.Box(-MAP_LIMIT, MAP_LIMIT, (2 * nj + 1, h, w), np.float32)
            self.observation_space = spaces.Dict({"vector": vector, "maps": maps})
        else:
            self.observation_space = vector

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
        h_map, w_map = J.shape[:2]
        label = np.asarray(obs["self_label"], np.float32)[::MAP_STRIDE, ::MAP_STRIDE][:h_map, :w_map]
        maps = np.concatenate([J.reshape(h_map, w_map, -1).transpose(2, 0, 1) / J_SCALE, label[None]])
        return {"vector": vector, "maps": np.clip(maps, -MAP_LIMIT, MAP_LIMIT).astype(np.float32)}


def make_rl_env(
    task: str = "reach",
    obs_set: str = "dije",
    distractor: str = "walk",
    flow: str = "dis",
    max_episode_steps: int = 200,
    task_kwargs: dict[str, Any] | None = None,
) -> gym.Env:
    """A task (``reach``, ``rake``, ``vacuum``) as an SB3 env: episodes of
    ``max_episode_steps`` frames, ``DIJEWrapper`` for the ``dije`` sets, the observation set,
    and ``info["is_success"]`` (SB3's success-rate logging) from the task."""
    import dije_gym
    from dije_gym.tasks import task_id

    if obs_set not in OBS_SETS:  # before an env (and its GL context) exists
        raise ValueError(f"unknown obs set {obs_set!r}; valid: {', '.join(OBS_SETS)}")
    kwargs = {**TASK_KWARGS, **(task_kwargs or {})}
    env = gym.make(task_id(task), distractor=distractor, max_episode_steps=max_episode_steps, **kwargs)
    if obs_set != "privileged":
        env = dije_gym.DIJEWrapper(env, flow=flow, stride=MAP_STRIDE)
    return RLObservation(env, obs_set)


def map_extractor_class():
    """``DIJEMapExtractor`` (defined on first use: it imports torch)."""
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class DIJEMapExtractor(BaseFeaturesExtractor):
        """A small CNN over the float J + self-label map; its features and the vector part
        (``dije_maps``) go through one linear layer. Unlike SB3's ``NatureCNN`` it takes
        signed floats as they are (no /255) and is sized for the ~15 x 20 maps of a 16 px
        stride."""

        def __init__(self, observation_space: spaces.Dict, features_dim: int = 128) -> None:
            super().__init__(observation_space, features_dim)
            channels = observation_space["maps"].shape[0]
            self.cnn = torch.nn.Sequential(  # sized for one CPU core: ~0.8 M MACs a map
                torch.nn.Conv2d(channels, 16, 3, padding=1),
                torch.nn.ReLU(),
                torch.nn.Conv2d(16, 32, 3, stride=2, padding=1),
                torch.nn.ReLU(),
                torch.nn.AdaptiveAvgPool2d((4, 4)),
                torch.nn.Flatten(),
            )
            vector_size = observation_space["vector"].shape[0]
            self.head = torch.nn.Sequential(
                torch.nn.Linear(32 * 16 + vector_size, features_dim), torch.nn.ReLU()
            )

        def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
            maps = self.cnn(observations["maps"])
            return self.head(torch.cat([maps, observations["vector"]], dim=1))

    return DIJEMapExtractor
