"""The one episode loop every measurement uses: ``bench servo``, ``eval`` and the RL
evaluation run a policy through ``run_episode`` and read the same metrics.

A policy is anything with ``act(obs) -> action``, optionally ``reset()`` (called after the
env's reset) and, for learning controllers, ``learns`` and ``exploring``. ``ModelPolicy``
gives an SB3 model that interface.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


class Policy(Protocol):
    def act(self, obs: Any) -> np.ndarray: ...


class ModelPolicy:
    """An SB3 model as a policy: its deterministic action."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def act(self, obs: Any) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]


FrameHook = Callable[[int, Any, dict], None]


def run_episode(
    env: gym.Env, policy: Policy, seed: int, frames: int, on_frame: FrameHook | None = None
) -> dict[str, Any]:
    """One episode of at most ``frames`` frames (fewer where the env ends it) from
    ``env.reset(seed=seed)``. ``on_frame(k, obs, info)`` sees every frame after its step.

    Returns, with frames counted from the reset (so a learner's exploration is included):

    - ``first_success``: the frame ``info["success"]`` first held (None: never);
    - ``segments``: one per target (the target moves every ``retarget_every`` frames of
      the task): ``reached`` (success at any frame of it), ``start_px`` and ``final_px`` (the
      error at its first and last frame);
    - ``start_px``, ``final_px``: the pixel error at the reset and at the last frame (the
      frame before it where the target moved on the last frame: nothing pursued that one);
      ``final_in_view``: whether the point was in the image then;
      ``runaway``: the episode ended with the point out of view, or further from its target
      than twice the error when that target was set (a retarget or a redefinition), and at
      least twice ``success_px``;
    - ``redefined_at``, ``back_after_redefine``: the frame p_self moved to a new site and
      the frames until it was first within success_px again (None where it did not happen);
    - ``track_error_px``: the median |p_self_est - p_self| over the frames p_self was in
      view (NaN without ``p_self_est`` in the observation, i.e. without ``DIJEWrapper``);
    - ``explored_frames``: for a policy that ``learns``, the frames of its first exploration.
    """
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    retarget_every = env.unwrapped.retarget_every
    start_px = segment_start = target_start = float(info["distance_px"])
    first_success = back = redefined_at = None
    reached = False
    initial_site = info["self_site"]
    explored = 0 if getattr(policy, "learns", False) else None
    segments: list[dict[str, Any]] = []
    track_error: list[float] = []
    k = 0
    for k in range(1, frames + 1):
        action = policy.act(obs)
        if explored is not None and explored == k - 1 and policy.exploring:
            explored = k  # still in the first exploration
        before, pursued = info, target_start
        obs, _, terminated, truncated, info = env.step(action)
        if not np.array_equal(info["p_target"], before["p_target"]):
            target_start = float(info["distance_px"])
        if retarget_every is not None and k % retarget_every == 0:
            # The target just moved: the segment ended on the frame before.
            segments.append(
                {"reached": reached, "start_px": segment_start, "final_px": before["distance_px"]}
            )
            reached, segment_start = False, float(info["distance_px"])
        reached = reached or info["success"]
        if info["success"] and first_success is None:
            first_success = k
        if redefined_at is None and info["self_site"] != initial_site:
            redefined_at = k
        if redefined_at is not None and back is None and info["within_success_px"]:
            back = k - redefined_at
        if info["self_in_view"] and "p_self_est" in obs:
            track_error.append(float(np.linalg.norm(obs["p_self_est"] - info["p_self"])))
        if on_frame is not None:
            on_frame(k, obs, info)
        if terminated or truncated:
            break
    last = info
    if retarget_every is None or k % retarget_every != 0:
        segments.append({"reached": reached, "start_px": segment_start, "final_px": info["distance_px"]})
    else:  # a target drawn on the last frame was never pursued: the episode ended the frame before
        last, target_start = before, pursued
    return {
        "seed": seed,
        "frames": k,
        "first_success": first_success,
        "segments": segments,
        "start_px": start_px,
        "final_px": float(last["distance_px"]),
        "final_in_view": bool(last["self_in_view"]),
        "runaway": not last["self_in_view"]
        or last["distance_px"] > 2 * max(target_start, env.unwrapped.success_px),
        "explored_frames": explored,
        "redefined_at": redefined_at,
        "back_after_redefine": back,
        "track_error_px": float(np.median(track_error)) if track_error else float("nan"),
    }


def success_summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The evaluation columns over episodes: success rate (first success at any frame), the
    median frame of the first success among those that succeeded, the median final error."""
    firsts = [r["first_success"] for r in results if r["first_success"] is not None]
    return {
        "episodes": len(results),
        "success_rate": float(np.mean([r["first_success"] is not None for r in results])),
        "median_first_success": float(np.median(firsts)) if firsts else float("nan"),
        "median_final_px": float(np.median([r["final_px"] for r in results])),
    }
