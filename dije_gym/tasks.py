"""The task registry: short names, gym ids and entry points, as plain strings.

It lives in the core because ``import dije_gym`` registers the ids; an entry point is a string,
so registering imports neither the envs nor mujoco (``gym.make`` does, on first use).
"""

from __future__ import annotations

MAX_EPISODE_STEPS = 600

TASKS: dict[str, str] = {"reach": "DIJE/Reach-v0", "rake": "DIJE/Rake-v0", "vacuum": "DIJE/Vacuum-v0"}

ENTRY_POINTS: dict[str, str] = {
    "DIJE/Reach-v0": "dije_gym.envs.reach:ReachEnv",
    "DIJE/Rake-v0": "dije_gym.envs.rake:RakeEnv",
    "DIJE/Vacuum-v0": "dije_gym.envs.vacuum:VacuumEnv",
}


def task_id(name: str) -> str:
    """``reach`` -> ``DIJE/Reach-v0``; a registered id passes through."""
    if name in ENTRY_POINTS:
        return name
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid: {', '.join(TASKS)} (or {', '.join(ENTRY_POINTS)})")
    return TASKS[name]


def register_tasks() -> None:
    """Register every task id with Gymnasium (once; a second call changes nothing)."""
    from gymnasium.envs.registration import register, registry

    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS)
