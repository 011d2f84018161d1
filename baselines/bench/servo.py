"""``dije-gym bench servo``: the controllers side by side on the servo tasks.

Tasks: Reach (the wrist), Rake and Vacuum (the tool's head). Each episode is ``frames``
long (600 = 20 s) with a new target every ``retarget_every`` frames (200) and, at frame
``redefine_at`` (400, or the first later frame where the new site is in view), p_self
redefined with a new target for it (the paper's second click: on Reach from the wrist to the
elbow, on the tool tasks from the tool's head to the left wrist). Every controller runs on
the same
wrapped env (``DIJEWrapper``, DIS flow by default), so the privileged ones see the same
scene; the learning ones start from J = 0 in every episode. Per episode:

- success on the first target (``info["success"]``: 10 frames within success_px) and the
  frame of the first success (from reset, so it includes the exploration);
- per target segment: reached or not, and the pixel error at its last frame;
- frames from the redefinition until p_self is first within success_px (episodes where the
  new site never came into view have no redefinition and count in neither direction);
- the tracker's error: median |p_self_est - p_self| over the frames p_self is in view;
- the self label's IoU against the moving robot-and-tool mask (``metrics.moving_self_mask``),
  median over every ``LABEL_EVERY``-th frame from ``LABEL_FROM`` on; and, apart, the share of
  the tool's moving pixels it covers and the share of the person's pixels it claims, each the
  mean over those frames where the tool, or the person, is in view (a mean, as the estimator
  benchmark's: a person labelled on a few frames would vanish in a median);
- the frames a learning controller explored before its first servo command.

``tools="family"`` runs Reach with each of ``n_tools`` generated tools
(``dije_gym.envs.tools.tool_family``) in the left hand, its tip the point: no tool was tuned
for; the tools with a passive hinge get their own rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dije_gym.baselines.bench.jobs import run_jobs
from dije_gym.baselines.controllers import CONTROLLERS, make_controller
from dije_gym.baselines.metrics import iou, labelled_share, moving_mask, moving_self_mask
from dije_gym.baselines.runner import run_episode
from dije_gym.labels import LABEL_DISTRACTOR, LABEL_TOOL
from dije_gym.tasks import TASKS, task_id

DISTRACTORS = ("none", "walk", "chair")
TOOL_SETS = ("shipped", "family")
LABEL_EVERY = 30  # frames between label measurements (each computes the exact ground truth)
LABEL_FROM = 60  # frames: the label is measured once the learners have explored a little


def run_servo_episode(
    controller: str,
    distractor: str,
    seed: int,
    task: str = "DIJE/Reach-v0",
    flow: str = "dis",
    frames: int = 600,
    retarget_every: int = 200,
    redefine_at: int | None = 400,
    record: Path | None = None,
    controller_kwargs: dict | None = None,
    tool: str | None = None,
    tool_group: str = "shipped",
    wrapper_kwargs: dict | None = None,
) -> dict:
    """One episode; with ``record`` also an MP4 (+ at p_self_est, x at p_target) and traces.
    ``tool``: a tool file for the task's hand (the task's own tool where None);
    ``wrapper_kwargs``: more ``DIJEWrapper`` arguments (``scale``, ``tracker_kwargs``, ...)."""
    import cv2
    import gymnasium as gym

    import dije_gym
    from dije_gym.viz import caption, draw_markers, overlay_labels

    cv2.setNumThreads(1)
    env = dije_gym.DIJEWrapper(
        gym.make(
            task,
            distractor=distractor,
            retarget_every=retarget_every,
            redefine_self_at=redefine_at,
            max_episode_steps=None,
            tool=tool,
        ),
        flow=flow,
        **(wrapper_kwargs or {}),
    )
    policy = make_controller(controller, env, seed, **(controller_kwargs or {}))
    fps = env.unwrapped.metadata["render_fps"]
    trace: list[list[float]] = []
    label_iou: list[float] = []
    tool_labelled: list[float] = []
    person_labelled: list[float] = []
    writer = None
    if record is not None:
        import imageio.v2 as imageio

        writer = imageio.get_writer(record.with_suffix(".mp4"), fps=fps, macro_block_size=1)

    def on_frame(k: int, obs: dict, info: dict) -> None:
        trace.append([k, *info["p_self"], *obs["p_self_est"], *info["p_target"]])
        if k >= LABEL_FROM and k % LABEL_EVERY == 0:
            gt = env.unwrapped.ground_truth()
            label = obs["self_label"].astype(bool)
            label_iou.append(iou(label, moving_self_mask(gt)))
            tool_labelled.append(labelled_share(label, moving_mask(gt, (LABEL_TOOL,))))
            person_labelled.append(labelled_share(label, gt.labels == LABEL_DISTRACTOR))
        if writer is not None:
            frame = overlay_labels(obs["image"], obs["self_label"], alpha=0.35)
            frame = draw_markers(frame, obs["p_self_est"], obs["target"])
            phase = "exploring" if getattr(policy, "exploring", False) else "servo"
            text = f"{controller} {distractor}  frame {k}  {phase}  error {info['distance_px']:.0f} px"
            writer.append_data(caption(frame, text))

    try:
        result = run_episode(env, policy, seed, frames, on_frame)
    finally:
        if writer is not None:
            writer.close()
        env.close()
    return {
        "controller": controller,
        "distractor": distractor,
        "task": task,
        "tool": tool,
        "tool_group": tool_group,
        "fps": fps,
        **result,
        "label_iou": _median(label_iou),
        "tool_labelled": _mean(tool_labelled),
        "person_labelled": _mean(person_labelled),
        "trace": trace if record is not None else None,
    }


def bench_servo(
    controllers: tuple[str, ...] = CONTROLLERS,
    distractors: tuple[str, ...] = DISTRACTORS,
    seeds: int = 10,
    flow: str = "dis",
    workers: int = 2,
    out_dir: str | Path = "outputs/bench_servo",
    frames: int = 600,
    servo_kwargs: dict | None = None,
    tasks: tuple[str, ...] = tuple(TASKS),
    tools: str = "shipped",
    n_tools: int = 20,
    first_seed: int = 0,
    family_seed: int = 0,
    wrapper_kwargs: dict | None = None,
) -> list[dict]:
    """All tasks x controllers x distractors x seeds in parallel processes; results.json in
    out_dir. ``servo_kwargs`` go to every ``ImageJacobianServo`` (gain, period, ...), not to
    random. ``tools="family"``: Reach with each of ``n_tools`` generated tools (written to
    ``out_dir/tools``, ``generate_tool(family_seed)`` on) instead of the tasks' own; episode
    seeds from ``first_seed``; ``wrapper_kwargs`` go to every episode's ``DIJEWrapper``."""
    for name in controllers:
        if name not in CONTROLLERS:
            raise ValueError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    if tools not in TOOL_SETS:
        raise ValueError(f"unknown tool set {tools!r}; valid: {', '.join(TOOL_SETS)}")
    ids = [task_id(t) for t in tasks]
    held: list[tuple[str | None, str]] = [(None, "shipped")]
    if tools == "family":
        from dije_gym.envs.tool_family import tool_family

        if ids != [TASKS["reach"]]:
            raise ValueError("tools='family' runs on the reach task only (tasks=('reach',))")
        family = tool_family(n_tools, seed=family_seed)
        held = [
            (str(t.write(Path(out_dir) / "tools")), "family, hinge" if t.hinge else "family") for t in family
        ]
    jobs = [
        {
            "task": t,
            "controller": c,
            "distractor": d,
            "seed": s,
            "flow": flow,
            "frames": frames,
            "controller_kwargs": None if c == "random" else servo_kwargs,
            "tool": tool,
            "tool_group": group,
            "wrapper_kwargs": wrapper_kwargs,
        }
        for t in ids
        for tool, group in held
        for c in controllers
        for d in distractors
        for s in range(first_seed, first_seed + seeds)
    ]
    return run_jobs(run_servo_episode, jobs, workers, out_dir, "bench servo")


def summarize(results: list[dict]) -> list[dict]:
    rows = []

    def key(r: dict) -> tuple:
        return r["task"], r.get("tool_group", "shipped"), r["controller"], r["distractor"]

    for group in dict.fromkeys(map(key, results)):
        t, tools, c, d = group
        runs = [r for r in results if key(r) == group]
        # Frames to the first success, among the episodes whose first target was reached (a
        # success on a later target, or after the redefinition, is not the first target's).
        firsts = [r["first_success"] for r in runs if r["segments"][0]["reached"]]
        first_target = [r["segments"][0]["reached"] for r in runs]
        segments = [s for r in runs for s in r["segments"]]
        explored = [r["explored_frames"] for r in runs if r["explored_frames"] is not None]
        backs = [r["back_after_redefine"] for r in runs if r["redefined_at"] is not None]
        backs_ok = [b for b in backs if b is not None]
        worst = max(runs, key=lambda r: r["final_px"])
        rows.append(
            {
                "task": t,
                "tools": tools,
                "controller": c,
                "distractor": d,
                "seeds": len(runs),
                "first_reached": int(np.sum(first_target)),
                "success_rate": float(np.mean(first_target)),
                "median_first_success": float(np.median(firsts)) if firsts else float("nan"),
                "targets_reached": float(np.mean([s["reached"] for s in segments])),
                "final_px": float(np.median([s["final_px"] for s in segments])),
                "worst_final_px": worst["final_px"],
                "worst_seed": worst["seed"],
                "runaways": sum(r["runaway"] for r in runs),
                "track_px": _median([r["track_error_px"] for r in runs]),
                "label_iou": _median([r.get("label_iou", np.nan) for r in runs]),
                "tool_labelled": _median([r.get("tool_labelled", np.nan) for r in runs]),
                "person_labelled": _median([r.get("person_labelled", np.nan) for r in runs]),
                "explored": float(np.median(explored)) if explored else float("nan"),
                "redefined": len(backs),
                "back_rate": float(np.mean([b is not None for b in backs])) if backs else float("nan"),
                "median_back": float(np.median(backs_ok)) if backs_ok else float("nan"),
            }
        )
    return rows


def _median(values: list[float]) -> float:
    """The median of the values that are not NaN (NaN where none is)."""
    kept = [v for v in values if not np.isnan(v)]
    return float(np.median(kept)) if kept else float("nan")


def _mean(values: list[float]) -> float:
    """The mean of the values that are not NaN (NaN where none is)."""
    kept = [v for v in values if not np.isnan(v)]
    return float(np.mean(kept)) if kept else float("nan")


def _cell(value: float, fmt: str) -> str:
    return "-" if np.isnan(value) else format(value, fmt)


def format_summary(rows: list[dict]) -> str:
    lines = [
        "| task | tools | controller | distractor | episodes | median frames explored | "
        "first target reached | median frames to first success | "
        "targets reached | median final error px | worst episode's final error px (seed) | runaways | "
        "median tracking error px | median self-label IoU (robot + tool) | "
        "share of the moving tool labelled self (median episode) | "
        "share of the person labelled self (median episode) | "
        "back within success_px after redefinition (episodes redefined) | median frames back |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['tools']} | {r['controller']} | {r['distractor']} | {r['seeds']} | "
            f"{_cell(r['explored'], '.0f')} | "
            f"{r['first_reached']}/{r['seeds']} ({r['success_rate']:.0%}) | "
            f"{_cell(r['median_first_success'], '.0f')} | {r['targets_reached']:.0%} | "
            f"{r['final_px']:.1f} | {r['worst_final_px']:.0f} ({r['worst_seed']}) | {r['runaways']} | "
            f"{_cell(r['track_px'], '.1f')} | {_cell(r['label_iou'], '.2f')} | "
            f"{_cell(r['tool_labelled'], '.2f')} | {_cell(r['person_labelled'], '.2f')} | "
            f"{_cell(100 * r['back_rate'], '.0f')} % ({r['redefined']}) | "
            f"{_cell(r['median_back'], '.0f')} |"
        )
    return "\n".join(lines)


def plot_trace(result: dict, path: str | Path, retarget_every: int = 200) -> None:
    """p_self (true and tracked) and p_target against time, u and v: the paper's result plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(result["trace"], float)
    fps = result["fps"]
    seconds = t[:, 0] / fps
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, i, name in ((axes[0], 0, "u"), (axes[1], 1, "v")):
        ax.plot(seconds, t[:, 1 + i], "r-", label="p_self (true)")
        ax.plot(seconds, t[:, 3 + i], "m--", label="p_self_est (tracked)")
        ax.plot(seconds, t[:, 5 + i], "g-", label="p_target")
        for f in range(retarget_every, int(t[-1, 0]) + 1, retarget_every):
            ax.axvline(f / fps, color="k", alpha=0.2)
        if result["redefined_at"] is not None:
            ax.axvline(result["redefined_at"] / fps, color="b", alpha=0.4, ls=":", label="p_self redefined")
        ax.set_ylabel(f"{name} (px)")
        ax.grid(alpha=0.3)
    title = (
        f"{result['task']}: {result['controller']} servo, {result['distractor']} distractor, "
        f"seed {result['seed']}"
    )
    axes[0].set_title(title)
    axes[1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def record_servo(
    out_dir: str | Path,
    controller: str = "dije",
    distractor: str = "walk",
    seed: int = 0,
    flow: str = "dis",
    task: str = "reach",
    wrapper_kwargs: dict | None = None,
    controller_kwargs: dict | None = None,
    frames: int = 600,
) -> Path:
    """One recorded episode, as ``bench servo`` runs it with the same arguments: MP4 and the
    p_self vs p_target plot (PNG)."""
    path = Path(out_dir) / f"servo_{task}_{controller}_{distractor}"
    result = run_servo_episode(
        controller,
        distractor,
        seed,
        task=task_id(task),
        flow=flow,
        frames=frames,
        record=path,
        controller_kwargs=controller_kwargs,
        wrapper_kwargs=wrapper_kwargs,
    )
    plot_trace(result, path.with_suffix(".png"))
    return path
