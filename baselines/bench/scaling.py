"""``dije-gym bench scaling``: steps/s of vector envs against the number of envs.

The bare task and the task wrapped in ``DIJEWrapper``, in Gymnasium's ``SyncVectorEnv`` (one
process) and ``AsyncVectorEnv`` (a worker process per env), for 1, 2, 4, ... envs up to the
cores this process may use. Parallel efficiency = (steps/s with n envs) / (n x steps/s of one
env in the same mode): 1 where n envs run n times as fast.
"""

from __future__ import annotations

import os
import time
from functools import partial

import gymnasium as gym
from tqdm import tqdm

MODES = ("sync", "async")


def _make(wrapped: bool, width: int, height: int) -> gym.Env:
    import dije_gym

    env = gym.make("DIJE/Reach-v0", distractor="walk", width=width, height=height)
    return dije_gym.DIJEWrapper(env) if wrapped else env


def vector_steps_per_second(n: int, mode: str, wrapped: bool, steps: int, width: int, height: int) -> float:
    """Env steps per second (all envs together) over ``steps`` vector steps after a warm-up."""
    fns = [partial(_make, wrapped, width, height)] * n
    # forkserver: workers fork from a fresh server, never from a process that has rendered
    vec = (
        gym.vector.SyncVectorEnv(fns)
        if mode == "sync"
        else gym.vector.AsyncVectorEnv(fns, context="forkserver")
    )
    try:
        vec.reset(seed=0)
        vec.action_space.seed(0)
        for _ in range(10):  # warm-up: GL contexts, numba, caches
            vec.step(vec.action_space.sample())
        start = time.perf_counter()
        for _ in range(steps):
            vec.step(vec.action_space.sample())
        return n * steps / (time.perf_counter() - start)
    finally:
        vec.close()


def env_counts(cores: int) -> list[int]:
    """1, 2, 4, ... up to ``cores`` (and ``cores`` itself)."""
    counts = [1]
    while counts[-1] * 2 <= cores:
        counts.append(counts[-1] * 2)
    return counts if counts[-1] == cores else [*counts, cores]


def bench_scaling(steps: int = 200, width: int = 320, height: int = 240) -> list[dict]:
    """Rows: env (bare / wrapped), mode, envs, steps/s, steps/s per env, parallel efficiency."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    grid = [(w, m, n) for w in (False, True) for m in MODES for n in env_counts(cores)]
    rows, single = [], {}
    for wrapped, mode, n in tqdm(grid, desc="bench scaling", unit="setting"):
        rate = vector_steps_per_second(n, mode, wrapped, steps, width, height)
        single.setdefault((wrapped, mode), rate)  # n = 1 comes first
        rows.append(
            {
                "env": "DIJEWrapper(Reach, walk)" if wrapped else "Reach (walk)",
                "mode": mode,
                "envs": n,
                "steps_per_s": rate,
                "per_env": rate / n,
                "efficiency": rate / (n * single[(wrapped, mode)]),
            }
        )
    return rows


def format_rows(rows: list[dict]) -> str:
    lines = [
        "| env | vector env | envs | steps/s (all envs) | steps/s per env | parallel efficiency |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['mode']} | {r['envs']} | {r['steps_per_s']:.0f} | {r['per_env']:.0f} | "
            f"{r['efficiency']:.2f} |"
        )
    return "\n".join(lines)


__all__ = ["MODES", "bench_scaling", "env_counts", "format_rows", "vector_steps_per_second"]
