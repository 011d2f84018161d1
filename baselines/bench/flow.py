"""``dije-gym bench flow``: what the flow costs and how close it comes to the exact flow, for
DIS's presets and settings on the working grid (``--scale``, 2: the RL envs').

Frames of Reach with the walking person, under uniformly random actions (what an RL agent
starts with) and under babbling, each frame pair given to every variant in turn (so that a
change in the machine's speed meets them alike), pinned to one core. Each variant runs as the
pipeline does, with the still test and without the guided run (which runs on fast frames only,
docs/performance.md). The end-point error |u - u_gt| is on the working grid, in the camera's
px, per frame the median over the moving robot and tool cells and over the moving
person's (exact flow above ``MOVING_PX``); the rows give the median over frames, the mean
and the 90th percentile (the worst frames).
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from dije_gym.flow import OpenCVFlow, to_grey
from dije_gym.labels import LABEL_DISTRACTOR, LABEL_ROBOT, LABEL_TOOL
from dije_gym.resolution import check_scale, downsample_flow, downsample_image

# Name: (backend, dis_settings). ``FinestScale`` counts the camera's pyramid levels (as
# ``OpenCVFlow`` takes it): dis_lean's own is 1, so 2 searches a level coarser.
VARIANTS: dict[str, tuple[str, dict]] = {
    "dis_lean": ("dis_lean", {}),
    "dis_changed": ("dis_changed", {}),
    "dis_medium": ("dis_medium", {}),
    "dis_lean, PatchStride 6": ("dis_lean", {"PatchStride": 6}),
    "dis_lean, GradientDescentIterations 8": ("dis_lean", {"GradientDescentIterations": 8}),
    "dis_lean, no mean normalisation": ("dis_lean", {"UseMeanNormalization": False}),
    "dis_lean, no spatial propagation": ("dis_lean", {"UseSpatialPropagation": False}),
    "dis_lean, a pyramid level coarser": ("dis_lean", {"FinestScale": 2}),
    "dis_fast": ("dis_fast", {}),
    "dis_ultrafast": ("dis_ultrafast", {}),
}
POLICIES = ("random", "babble")
# Exact flow, px of the camera's frame, above which a robot or tool cell counts as moving.
MOVING_PX = 0.1
# Frames at an episode's start left out (the arm at rest, nothing to measure).
SETTLE_FRAMES = 5
# Fewest person cells a frame needs for its person error.
MIN_PERSON_CELLS = 20


def _episode_pairs(seed: int, policy: str, frames: int, scale: int):
    """(previous, current, exact flow, moving own cells, moving person cells) on the grid for each
    frame pair of one episode."""
    import dije_gym.envs  # noqa: F401  (registers the tasks)
    from dije_gym.baselines import MotorBabbling

    env = gym.make("DIJE/Reach-v0", distractor="walk")
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    babbler = MotorBabbling(env, seed=seed) if policy == "babble" else None
    previous = downsample_image(to_grey(obs["image"]), scale)
    pairs = []
    for k in range(frames):
        obs, *_ = env.step(babbler.act(obs) if babbler else env.action_space.sample())
        gt = env.unwrapped.ground_truth()
        current = downsample_image(to_grey(obs["image"]), scale)
        exact = np.where(gt.flow_valid[..., None], gt.flow, np.nan)
        flow = downsample_flow(exact, scale) * scale  # camera px
        labels = gt.labels[scale // 2 :: scale, scale // 2 :: scale]
        valid = np.isfinite(flow[..., 0])
        moving = valid & (np.hypot(flow[..., 0], flow[..., 1]) > MOVING_PX)
        own = np.isin(labels, (LABEL_ROBOT, LABEL_TOOL)) & moving
        person = (labels == LABEL_DISTRACTOR) & moving
        if k >= SETTLE_FRAMES:
            pairs.append((previous, current, flow, own, person))
        previous = current
    env.close()
    return pairs


def bench_flow(
    seeds: int = 2, frames: int = 200, scale: int = 2, variants: tuple[str, ...] | None = None
) -> list[dict]:
    """Rows: variant, ms a frame pair (median), its ratio to the first variant's, and the
    end-point errors (camera px) on the moving robot and tool cells and on the person's."""
    names = tuple(VARIANTS) if variants is None else variants
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise ValueError(
            f"unknown flow variants {unknown}; valid (';'-separated for --variants): {'; '.join(VARIANTS)}"
        )
    check_scale(scale, 240, 320)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import cv2

    cv2.setNumThreads(1)
    flows = {
        n: OpenCVFlow(VARIANTS[n][0], scale, guided=False, dis_settings=VARIANTS[n][1], refute_box=0)
        for n in names
    }
    seconds: dict[str, list[float]] = {n: [] for n in names}
    own_err: dict[str, list[float]] = {n: [] for n in names}
    person_err: dict[str, list[float]] = {n: [] for n in names}
    episodes = [(seed, policy) for seed in range(seeds) for policy in POLICIES]
    for seed, policy in tqdm(episodes, desc="flow episodes", unit="episode"):
        for previous, current, exact, own, person in _episode_pairs(seed, policy, frames, scale):
            for name, flow in flows.items():
                start = time.perf_counter()
                u = flow(previous, current)
                seconds[name].append(time.perf_counter() - start)
                error = np.hypot(*np.moveaxis(u * scale - exact, -1, 0))
                if own.any():
                    own_err[name].append(float(np.median(error[own])))
                if person.sum() >= MIN_PERSON_CELLS:
                    person_err[name].append(float(np.median(error[person])))
    base = float(np.median(seconds[names[0]]))
    rows = []
    for name in names:
        ms = float(np.median(seconds[name]))
        rows.append(
            {
                "variant": name,
                "ms": 1000 * ms,
                "ratio": ms / base,
                "own_median": float(np.median(own_err[name])),
                "own_mean": float(np.mean(own_err[name])),
                "own_p90": float(np.percentile(own_err[name], 90)),
                "person_median": float(np.median(person_err[name])) if person_err[name] else float("nan"),
                "pairs": len(seconds[name]),
            }
        )
    return rows


def format_rows(rows: list[dict]) -> str:
    lines = [
        "| flow | ms a frame pair | ratio | robot and tool EPE, median | mean | 90th pct. "
        "| person EPE, median |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['ms']:.2f} | {r['ratio']:.2f}x | {r['own_median']:.3f} | "
            f"{r['own_mean']:.3f} | {r['own_p90']:.3f} | {r['person_median']:.3f} |"
        )
    return "\n".join(lines)
