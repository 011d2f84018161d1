"""``dije-gym bench env``: env steps/s with the head-camera image, beside Gymnasium's
Reacher-v5 rendering rgb_array at the same size in the same process, ground-truth time, and
the env wrapped in ``DIJEWrapper`` (the whole DIJE pipeline per step).

Pinned to one CPU core by default (the renderer's threads included) so that the figure does
not depend on how many cores the machine has.
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm


def _steps_per_second(env: gym.Env, steps: int, render: bool, label: str) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    for a in actions[:20]:  # warm-up: GL context, caches
        env.step(a)
    start = time.perf_counter()
    for a in tqdm(actions, desc=label, unit="step", leave=False):
        _, _, terminated, truncated, _ = env.step(a)
        if render:
            env.render()
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def _ground_truth_ms(env: gym.Env, frames: int = 300) -> tuple[float, float]:
    """Median ms of ``ground_truth()`` over a babbling episode: asked every frame (the previous
    frame's render is reused) and asked every other frame (two renders a call)."""
    from dije_gym.baselines import MotorBabbling

    policy = MotorBabbling(env, seed=0)
    timings: dict[bool, list[float]] = {True: [], False: []}
    for every_frame in (True, False):
        obs, _ = env.reset(seed=0)
        policy.reset()
        for k in range(frames):
            obs, *_ = env.step(policy.act(obs))
            if every_frame or k % 2:
                start = time.perf_counter()
                env.unwrapped.ground_truth()
                timings[every_frame].append(time.perf_counter() - start)
    return 1000 * float(np.median(timings[True])), 1000 * float(np.median(timings[False]))


def bench_env(steps: int = 1000, width: int = 320, height: int = 240, one_core: bool = True) -> list[dict]:
    """Rows: name, steps/s, ratio to Reacher-v5, and for the DIJE rows ground-truth ms."""
    if one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import dije_gym.envs  # noqa: F401  (registers; picks the GL backend, Reacher-v5 renders with it too)

    reacher = gym.make("Reacher-v5", render_mode="rgb_array", width=width, height=height)
    rows = [
        {
            "env": f"Reacher-v5 (rgb_array, {width}x{height})",
            "steps_per_s": _steps_per_second(reacher, steps, True, "Reacher-v5"),
        }
    ]
    reacher.close()
    for distractor in ("none", "walk"):
        env = gym.make("DIJE/Reach-v0", distractor=distractor, width=width, height=height)
        sps = _steps_per_second(env, steps, False, f"DIJE/Reach-v0 {distractor}")
        every, on_demand = _ground_truth_ms(env)
        env.close()
        rows.append(
            {
                "env": f"DIJE/Reach-v0 (distractor={distractor}, image {width}x{height})",
                "steps_per_s": sps,
                "ground_truth_ms": every,
                "ground_truth_on_demand_ms": on_demand,
            }
        )
    for flow in ("dis", "gt"):  # the full DIJE observation: flow, estimator, labels, tracker
        import cv2

        cv2.setNumThreads(1)
        wrapped = dije_gym.DIJEWrapper(
            gym.make("DIJE/Reach-v0", distractor="walk", width=width, height=height), flow=flow
        )
        sps = _steps_per_second(wrapped, steps, False, f"DIJEWrapper flow={flow}")
        wrapped.close()
        rows.append({"env": f"DIJEWrapper(DIJE/Reach-v0, walk), flow={flow}", "steps_per_s": sps})
    base = rows[0]["steps_per_s"]
    for row in rows:
        row["ratio"] = row["steps_per_s"] / base
    return rows


def format_rows(rows: list[dict]) -> str:
    lines = [
        "| env | steps/s | ratio to Reacher-v5 | ground_truth() ms, every frame | on demand |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        gt = [f"{r[k]:.1f}" if k in r else "-" for k in ("ground_truth_ms", "ground_truth_on_demand_ms")]
        lines.append(f"| {r['env']} | {r['steps_per_s']:.0f} | {r['ratio']:.2f}x | {gt[0]} | {gt[1]} |")
    return "\n".join(lines)
