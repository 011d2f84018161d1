"""``dije-gym bench rl``: the SB3 agents beside the scripted servos, a table and a
learning-curve figure per task.

A run is ``task/algo/obs/steps`` or ``task/algo/obs/steps/seeds`` (``DEFAULT_RUNS``: every
algorithm x observation set on Reach, three seeds where a run is cheap or central, SAC on
privileged Rake and Vacuum). Every run and seed
without a saved model of the same budget is trained (``train.train``, one process per
worker, one torch thread each); then every model, and the scripted DIJE servo and oracle
(``SCRIPTED``), are evaluated under one protocol (``train._run_episodes``: deterministic,
seeds the training never drew, the walking person). Per run the table also gives the env
steps to the first evaluation during training with at least ``SOLVED`` success (the learning
curve's own evaluations).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dije_gym.baselines.bench.jobs import run_jobs
from dije_gym.baselines.rl.observations import OBS_SETS
from dije_gym.baselines.rl.train import ALGOS

DEFAULT_RUNS = (
    "reach/sac/privileged/20000/3",
    "reach/td3/privileged/20000/3",
    "reach/ppo/privileged/50000",
    "reach/sac/dije/20000/3",
    "reach/td3/dije/20000",
    "reach/ppo/dije/30000",
    "reach/sac/dije_maps/10000",
    "reach/td3/dije_maps/10000",
    "reach/ppo/dije_maps/20000",
    "rake/sac/privileged/20000",
    "vacuum/sac/privileged/20000",
)
SCRIPTED = ("dije", "oracle")
SOLVED = 0.8  # 4 of the 5 evaluation episodes during training


@dataclass(frozen=True)
class RunSpec:
    task: str
    algo: str
    obs_set: str
    steps: int
    seeds: int | None = None  # None: the bench's --seeds

    @classmethod
    def parse(cls, text: str) -> RunSpec:
        """``reach/sac/dije/20000`` or ``reach/sac/dije/20000/3`` (3 seeds) -> RunSpec; a clear
        ValueError for anything else."""
        from dije_gym.tasks import TASKS

        parts = text.split("/")
        numbers = parts[3:]
        if len(parts) not in (4, 5) or not all(n.isdigit() and int(n) >= 1 for n in numbers):
            raise ValueError(
                f"a run is task/algo/obs/steps[/seeds] (e.g. reach/sac/dije/20000/3), got {text!r}"
            )
        task, algo, obs_set = parts[:3]
        for name, value, valid in (
            ("task", task, TASKS),
            ("algo", algo, ALGOS),
            ("obs set", obs_set, OBS_SETS),
        ):
            if value not in valid:
                raise ValueError(f"unknown {name} {value!r} in run {text!r}; valid: {', '.join(valid)}")
        return cls(task, algo, obs_set, *(int(n) for n in numbers))

    def folder(self, out_dir: Path, seed: int) -> Path:
        return out_dir / f"{self.task}_{self.algo}_{self.obs_set}_s{seed}"


def _trained(run: Path, steps: int) -> bool:
    config = run / "config.json"
    return (
        (run / "model.zip").is_file()
        and config.is_file()
        and json.loads(config.read_text())["steps"] == steps
    )


def _train_job(task: str, algo: str, obs_set: str, steps: int, seed: int, out_dir: str) -> str:
    import torch

    from dije_gym.baselines.rl.train import train

    torch.set_num_threads(1)  # one worker per core
    return str(train(task, algo, obs_set, steps, seed, out_dir, progress=False))


def _eval_job(
    episodes: int, distractor: str, frames: int, model: str = "", task: str = "", scripted: str = ""
) -> dict:
    import torch

    from dije_gym.baselines.rl.train import evaluate, evaluate_scripted

    torch.set_num_threads(1)
    if scripted:
        return evaluate_scripted(scripted, task, episodes, distractor, frames)
    return {**evaluate(model, episodes, distractor, frames), "run": str(Path(model).parent)}


def steps_to_solve(run: str | Path, level: float = SOLVED) -> float:
    """Env steps at the first evaluation during training with success >= ``level`` (NaN if none)."""
    from dije_gym.baselines.rl.train import eval_curve

    steps, success = eval_curve(run)
    hit = np.flatnonzero(success >= level)
    return float(steps[hit[0]]) if hit.size else math.nan


def bench_rl(
    runs: tuple[str, ...] = DEFAULT_RUNS,
    seeds: int = 1,
    out_dir: str | Path = "runs",
    workers: int = 2,
    episodes: int = 10,
    distractor: str = "walk",
    frames: int = 200,
) -> list[dict]:
    """Train what is missing, evaluate everything; returns one result per model and per
    scripted controller and task (also ``out_dir/results.json``)."""
    out = Path(out_dir)
    specs = [RunSpec.parse(r) for r in runs]  # every spec checked before anything runs
    runs_and_seeds = [(s, seed) for s in specs for seed in range(s.seeds or seeds)]
    jobs = [
        {
            "task": s.task,
            "algo": s.algo,
            "obs_set": s.obs_set,
            "steps": s.steps,
            "seed": seed,
            "out_dir": str(out),
        }
        for s, seed in runs_and_seeds
        if not _trained(s.folder(out, seed), s.steps)
    ]
    if jobs:
        # The saved model is a training job's result and _trained its resume: a record of a
        # job whose model was since deleted must not stand in for it.
        run_jobs(_train_job, jobs, workers, out / "training", "train", resume=False)
    protocol = {"episodes": episodes, "distractor": distractor, "frames": frames}
    tasks = list(dict.fromkeys(s.task for s in specs))
    evals = [{**protocol, "task": t, "scripted": c} for t in tasks for c in SCRIPTED]
    evals += [{**protocol, "model": str(s.folder(out, seed) / "model.zip")} for s, seed in runs_and_seeds]
    results = run_jobs(_eval_job, evals, workers, out, "evaluate")
    for r in results:
        if "run" in r:
            r["steps_to_solve"] = steps_to_solve(r["run"])
    (out / "results.json").write_text(json.dumps(results))
    return results


def format_table(results: list[dict], task: str) -> str:
    """A Markdown table of one task: the agents (mean over seeds) and the scripted servos."""
    header = (
        "| agent | obs set | trained steps | seeds | first target reached | median frames to first "
        f"success | median final error px | steps to {SOLVED:.0%} evaluation success |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    rows = [header]
    groups: dict[tuple, list[dict]] = {}
    for r in results:
        if r["task"] == task:
            groups.setdefault((r["algo"], r["obs_set"], r["steps"]), []).append(r)
    for (algo, obs_set, steps), rs in groups.items():
        firsts = [r["median_first_success"] for r in rs if not math.isnan(r["median_first_success"])]
        solve = [r.get("steps_to_solve", math.nan) for r in rs]
        solved = [s for s in solve if not math.isnan(s)]
        agent = f"scripted {algo} servo" if obs_set == "scripted" else algo.upper()
        rows.append(
            f"| {agent} | {obs_set} | {steps} | {len(rs) if obs_set != 'scripted' else '-'} | "
            f"{np.mean([r['success_rate'] for r in rs]):.0%} | "
            f"{f'{np.median(firsts):.0f}' if firsts else '-'} | "
            f"{np.median([r['median_final_px'] for r in rs]):.1f} | "
            f"{'-' if obs_set == 'scripted' else _solve_text(solved, len(rs))} |"
        )
    return "\n".join(rows)


def _solve_text(solved: list[float], n: int) -> str:
    if not solved:
        return "not reached"
    text = f"{np.median(solved):.0f}"
    return text if len(solved) == n else f"{text} ({len(solved)} of {n} seeds)"


def plot_task(results: list[dict], task: str, path: str | Path) -> None:
    """The task's evaluation curves, a panel per observation set and a colour per algorithm
    (mean over seeds, the band their range), the scripted servos' success rates dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dije_gym.baselines.rl.train import draw_references, eval_curve

    panels: dict[str, dict[str, list[str]]] = {}
    references = {}
    for r in results:
        if r["task"] != task:
            continue
        if r["obs_set"] == "scripted":
            references[f"scripted {r['algo']} servo"] = r["success_rate"]
        else:
            panels.setdefault(r["obs_set"], {}).setdefault(r["algo"], []).append(r["run"])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), sharey=True, squeeze=False)
    for ax, (obs_set, algos) in zip(axes[0], panels.items(), strict=True):
        for algo, runs in algos.items():
            curves = [eval_curve(run) for run in runs]
            n = min(len(steps) for steps, _ in curves)
            steps, success = curves[0][0][:n], np.array([c[1][:n] for c in curves])
            seeds = f"{len(runs)} seed{'s' if len(runs) > 1 else ''}"
            line = ax.plot(steps, success.mean(0), "o-", ms=3, label=f"{algo.upper()} ({seeds})")[0]
            if len(runs) > 1:
                ax.fill_between(steps, success.min(0), success.max(0), color=line.get_color(), alpha=0.2)
        draw_references(ax, references)
        ax.set_title(f"{task}, {obs_set}", fontsize=10)
        ax.set_xlabel("env steps")
        ax.set_ylim(-0.02, 1.08)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    axes[0][0].set_ylabel("evaluation success rate")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
