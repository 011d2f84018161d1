"""``dije-gym bench scaling``: steps/s of vector envs against the number of envs.

The bare task, the task wrapped in ``DIJEWrapper`` (the reference pipeline) and the RL env
(``wrap_rl_env``: the lean flow on 2 x 2 cells, the ``dije`` vector observation), in
Gymnasium's ``SyncVectorEnv`` (one process) and ``AsyncVectorEnv`` (a worker process per env),
for 1, 2, 4, ... envs up to the cores this process may use. Parallel efficiency = (steps/s
with n envs) / (n x steps/s of one env in the same mode): 1 where n envs run n times as fast.
"""

from __future__ import annotations

import os
import time
from functools import partial

import gymnasium as gym
from tqdm import tqdm

MODES = ("sync", "async")
# The envs timed, by kind: their rows' names.
KINDS = {
    "bare": "Reach (walk)",
    "wrapper": "DIJEWrapper(Reach, walk)",
    "rl": "wrap_rl_env(Reach, walk, obs_set='dije')",
}


def _make(kind: str, width: int, height: int) -> gym.Env:
    import dije_gym
    from dije_gym.baselines.rl.observations import wrap_rl_env

    env = gym.make("DIJE/Reach-v0", distractor="walk", width=width, height=height)
    if kind == "bare":
        return env
    return dije_gym.DIJEWrapper(env) if kind == "wrapper" else wrap_rl_env(env, "dije")


def vector_steps_per_second(n: int, mode: str, kind: str, steps: int, width: int, height: int) -> float:
    """Env steps per second (all envs together) of ``n`` envs of ``kind`` (``KINDS``) over
    ``steps`` vector steps after a warm-up."""
    if kind not in KINDS:
        raise ValueError(f"unknown env kind {kind!r}; valid: {', '.join(KINDS)}")
    fns = [partial(_make, kind, width, height)] * n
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
    """Rows: env (``KINDS``), mode, envs, steps/s, steps/s per env, parallel efficiency."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    grid = [(kind, m, n) for kind in KINDS for m in MODES for n in env_counts(cores)]
    rows, single = [], {}
    for kind, mode, n in tqdm(grid, desc="bench scaling", unit="setting"):
        rate = vector_steps_per_second(n, mode, kind, steps, width, height)
        single.setdefault((kind, mode), rate)  # n = 1 comes first
        rows.append(
            {
                "env": KINDS[kind],
                "mode": mode,
                "envs": n,
                "steps_per_s": rate,
                "per_env": rate / n,
                "efficiency": rate / (n * single[(kind, mode)]),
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


__all__ = ["KINDS", "MODES", "bench_scaling", "env_counts", "format_rows", "vector_steps_per_second"]
