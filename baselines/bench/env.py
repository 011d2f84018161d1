"""``dije-gym bench env``: env steps/s with the head-camera image, beside Gymnasium's
Reacher-v5 rendering rgb_array at the same size in the same process, ground-truth time, and
the env wrapped in ``DIJEWrapper`` (the whole DIJE pipeline per step) at each of ``WRAPPED``'s
flows and working resolutions, and as the RL envs step it (``wrap_rl_env``: the lean flow on
2 x 2 cells, no dense keys, the ``dije`` vector observation), with DIJE's own cost a step: the
wrapped step's time less the task's step inside it (flow, estimator, labels, gate, tracker and
the observation).

Pinned to one CPU core by default (the renderer's threads included) so that the figure does
not depend on how many cores the machine has.
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

# Wrapped rows: flow backend and working-resolution cell size (DIJEWrapper's flow and scale).
WRAPPED = (("dis", 1), ("dis", 2), ("dis_lean", 2), ("dis_changed", 2), ("gt", 1))
ROUNDS = 5  # turns the interleaved envs take
RL_ROW_SET = "dije"  # the RL envs' row: make_rl_env's DIJE vector set


class _Timed(gym.Wrapper):
    """Keeps the seconds of each inner step, so that the wrapper above it can be timed apart."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seconds: list[float] = []

    def step(self, action):
        start = time.perf_counter()
        out = self.env.step(action)
        self.seconds.append(time.perf_counter() - start)
        return out


def _steps_per_second(env: gym.Env, steps: int, render: bool, label: str) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    for a in actions[:20]:  # warm-up: GL context (Reacher's opens on its first render), caches
        env.step(a)
        if render:
            env.render()
    start = time.perf_counter()
    for a in tqdm(actions, desc=label, unit="step", leave=False):
        _, _, terminated, truncated, _ = env.step(a)
        if render:
            env.render()
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def _interleaved_step_seconds(envs: dict[str, gym.Env], steps: int) -> dict[str, list[float]]:
    """Each env's seconds per step over ``steps`` random actions, run in ``ROUNDS`` rounds that
    take turns, so that a change in the machine's speed (a shared machine's moves by 2x within
    minutes) meets every env alike."""
    actions = {}
    for name, env in envs.items():
        env.reset(seed=0)
        env.action_space.seed(0)
        actions[name] = [env.action_space.sample() for _ in range(steps)]
        for a in actions[name][:20]:  # warm-up: GL context, caches, compilation
            env.step(a)
        env.reset(seed=0)
        timed = _find_timed(env)
        if timed is not None:
            timed.seconds.clear()
    seconds: dict[str, list[float]] = {name: [] for name in envs}
    chunk = -(-steps // ROUNDS)
    with tqdm(total=steps * len(envs), desc="bare and wrapped, interleaved", unit="step", leave=False) as bar:
        for start in range(0, steps, chunk):
            for name, env in envs.items():
                for a in actions[name][start : start + chunk]:
                    tick = time.perf_counter()
                    _, _, terminated, truncated, _ = env.step(a)
                    seconds[name].append(time.perf_counter() - tick)
                    if terminated or truncated:
                        env.reset()
                    bar.update()
    return seconds


class _Accumulating:
    """``fn``, adding the seconds of each call to ``total[0]``; its other attributes are
    ``fn``'s (the wrapper reads the flow backend's ``unrefuted`` after calling it)."""

    def __init__(self, fn, total: list[float]) -> None:
        self._fn, self._total = fn, total

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self._fn(*args, **kwargs)
        finally:
            self._total[0] += time.perf_counter() - start

    def __getattr__(self, name: str):
        return getattr(self._fn, name)


def _stage_breakdown(env: gym.Env, steps: int) -> dict[str, tuple[float, float]]:
    """Median and mean ms a step of each stage of the ``DIJEWrapper`` in ``env`` (and of the
    RL observation above it), and of the rest of DIJE's own cost (grey conversion, averaging,
    the wrapper's glue), over ``steps`` random actions. Each stage's callables are wrapped on
    the instances (an instance attribute shadows the method, so the wrapper's step calls the
    timed one)."""
    from dije_gym import DIJEWrapper
    from dije_gym.baselines.rl.observations import RLObservation

    wrapper = env
    while not isinstance(wrapper, DIJEWrapper):
        wrapper = wrapper.env
    stages = {
        "flow (DIS, still test)": [(wrapper, "_flow")],
        "estimator step": [(wrapper.estimator, "step")],
        # Algorithm 2 runs where a frame's label is asked for (the tracker's new keys, for
        # some): its time then counts in the tracker's stage as well.
        "labels (Algorithms 1 and 2)": [(wrapper.recognizer, "advance"), (wrapper.recognizer, "assign")],
        "motion gate": [(wrapper.gate, "advance")],
        "tracker": [(wrapper.tracker, "predict"), (wrapper.tracker, "update")],
        "observation": [(wrapper, "_augment")]
        + ([(env, "observation")] if isinstance(env, RLObservation) else []),
    }
    totals = {stage: [0.0] for stage in stages}
    for stage, calls in stages.items():
        for owner, name in calls:
            setattr(owner, name, _Accumulating(getattr(owner, name), totals[stage]))
    timed = _find_timed(env)
    env.reset(seed=1)
    env.action_space.seed(1)
    ms: dict[str, list[float]] = {stage: [] for stage in [*stages, "rest (grey, averaging, glue)"]}
    for _ in tqdm(range(steps), desc="stages", unit="step", leave=False):
        for total in totals.values():
            total[0] = 0.0
        tick = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        own = time.perf_counter() - tick - timed.seconds[-1]
        for stage, total in totals.items():
            ms[stage].append(1000 * total[0])
        ms["rest (grey, averaging, glue)"].append(1000 * (own - sum(t[0] for t in totals.values())))
        if terminated or truncated:
            env.reset()
    return {stage: (float(np.median(v)), float(np.mean(v))) for stage, v in ms.items()}


def _find_timed(env: gym.Env) -> _Timed | None:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, _Timed):
            return env
        env = env.env
    return None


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
    """Rows: name, steps/s, ratio to Reacher-v5, for the task rows ground-truth ms, for the
    wrapped rows the ratio to the bare task (walking person) and DIJE's own ms a step."""
    if one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import dije_gym.envs  # noqa: F401  (registers; picks the GL backend, Reacher-v5 renders with it too)
    from dije_gym.baselines.rl.observations import wrap_rl_env

    reacher = gym.make("Reacher-v5", render_mode="rgb_array", width=width, height=height)
    rows = [
        {
            "env": f"Reacher-v5 (rgb_array, {width}x{height})",
            "steps_per_s": _steps_per_second(reacher, steps, True, "Reacher-v5"),
        }
    ]
    reacher.close()
    env = gym.make("DIJE/Reach-v0", distractor="none", width=width, height=height)
    rows.append(_task_row(env, _steps_per_second(env, steps, False, "DIJE/Reach-v0 none"), width, height))
    import cv2

    cv2.setNumThreads(1)
    # The bare task with the walking person and the wrapped ones (the full DIJE observation:
    # flow, estimator, labels, tracker), timed in turns; a _Timed below each wrapper times the
    # task's own step inside it.
    envs: dict[str, gym.Env] = {
        "bare": gym.make("DIJE/Reach-v0", distractor="walk", width=width, height=height)
    }
    for flow, scale in WRAPPED:
        task = _Timed(gym.make("DIJE/Reach-v0", distractor="walk", width=width, height=height))
        envs[f"DIJEWrapper(DIJE/Reach-v0, walk), flow={flow}, scale={scale}"] = dije_gym.DIJEWrapper(
            task, flow=flow, scale=scale
        )
    # What an RL agent steps: make_rl_env's pipeline and its vector observation.
    task = _Timed(gym.make("DIJE/Reach-v0", distractor="walk", width=width, height=height))
    rl_name = f"wrap_rl_env(DIJE/Reach-v0, walk, obs_set={RL_ROW_SET!r})"
    envs[rl_name] = wrap_rl_env(task, RL_ROW_SET)
    seconds = _interleaved_step_seconds(envs, steps)
    bare = len(seconds["bare"]) / sum(seconds["bare"])
    rows.append(_task_row(envs.pop("bare"), bare, width, height))
    for name, env in envs.items():
        total = np.asarray(seconds[name])
        own = 1000 * (total - np.asarray(_find_timed(env).seconds))
        stages = _stage_breakdown(env, steps) if name == rl_name else None
        env.close()
        sps = len(total) / total.sum()
        rows.append(
            {
                "env": name,
                "steps_per_s": sps,
                "to_bare": sps / bare,
                "dije_ms": float(np.median(own)),
                "dije_mean_ms": float(np.mean(own)),
            }
        )
        if stages is not None:
            rows[-1]["stages"] = stages
    base = rows[0]["steps_per_s"]
    for row in rows:
        row["ratio"] = row["steps_per_s"] / base
    return rows


def _task_row(env: gym.Env, steps_per_s: float, width: int, height: int) -> dict:
    """A bare task's row, with its ground-truth times; closes ``env``."""
    every, on_demand = _ground_truth_ms(env)
    distractor = env.unwrapped.config.distractor
    env.close()
    return {
        "env": f"DIJE/Reach-v0 (distractor={distractor}, image {width}x{height})",
        "steps_per_s": steps_per_s,
        "ground_truth_ms": every,
        "ground_truth_on_demand_ms": on_demand,
    }


def format_stages(rows: list[dict]) -> str:
    """The stage table of the row that has one (the RL env's), or ""."""
    timed = [r for r in rows if "stages" in r]
    if not timed:
        return ""
    stages = timed[0]["stages"]
    total = sum(median for median, _ in stages.values())
    lines = [
        f"DIJE's own cost a step by stage, {timed[0]['env']}:",
        "",
        "| stage | ms a step, median | mean | share of the summed medians |",
        "|---|---|---|---|",
    ]
    for stage, (median, mean) in stages.items():
        lines.append(f"| {stage} | {median:.2f} | {mean:.2f} | {median / total:.0%} |")
    return "\n".join(lines)


def format_rows(rows: list[dict]) -> str:
    lines = [
        "| env | steps/s | ratio to Reacher-v5 | ground_truth() ms, every frame | on demand "
        "| ratio to the bare task | DIJE ms a step, median | mean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [f"{r[k]:.1f}" if k in r else "-" for k in ("ground_truth_ms", "ground_truth_on_demand_ms")]
        cells.append(f"{r['to_bare']:.2f}x" if "to_bare" in r else "-")
        cells += [f"{r[k]:.1f}" if k in r else "-" for k in ("dije_ms", "dije_mean_ms")]
        lines.append(
            f"| {r['env']} | {r['steps_per_s']:.0f} | {r['ratio']:.2f}x | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)
