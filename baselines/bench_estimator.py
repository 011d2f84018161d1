"""``dije-gym bench estimator``: DIJE measured against the exact ground truth on Reach.

The robot babbles (``MotorBabbling``, seeded; by default as gently as the servo explores) for
``seconds``; every frame each flow backend
computes the flow once and feeds one estimator per transport mode (all see the same motion),
and each estimator feeds its own ``SelfRecognizer``. Every ``every`` frames, against the
ground truth:

- J error: median over moving robot pixels (robot pixels the active joints move) of
  |J_est - J_gt|_F / |J_gt|_F;
- self IoU: the self label against the moving-robot mask;
- leak-out: the fraction of the person's pixels labelled self;
- the same two for the label after ``MotionGate`` (the wrapper's default ``self_label``);
- the motion-magnitude baseline's IoU (|flow| > 0.5 px), per flow backend;
- whether the person's image touches the moving arm (the overlap frames).

Jobs (seed x distractor) run in parallel processes. Writes a Markdown table (mean +- std over
seeds of each metric averaged over the last 5 s), a J-error-vs-time plot and, for one run, the paper's process
figure as PNG + MP4 (flow and each J column in HSV, the cluster map, the self label).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dije_gym.baselines.episodes import run_jobs

TRANSPORT_ORDER = ("observed", "predicted", "fixed_point", "none")
# The babbling of the servo's exploration (``ImageJacobianServo``): at full speed in a 0.4 rad
# box a limb moves ~15 px a frame, which outruns both the flow and the transport (README).
BABBLE_SPEED, BABBLE_SPREAD = 0.3, 0.15
FLOW_ORDER = ("farneback", "dis_medium", "gt")
METRICS = ("j_error", "iou", "leak", "iou_gated", "leak_gated")


def run_episode(
    seed: int,
    distractor: str,
    seconds: float = 20.0,
    flows: tuple[str, ...] = FLOW_ORDER,
    transports: tuple[str, ...] = TRANSPORT_ORDER,
    every: int = 30,
    estimator_kwargs: dict | None = None,
    record: Path | None = None,
    babble_speed: float = BABBLE_SPEED,
    babble_spread: float = BABBLE_SPREAD,
    gate_kwargs: dict | None = None,
) -> dict:
    """One babbling episode; returns time series per (flow, transport) and per flow."""
    import cv2
    import gymnasium as gym

    import dije_gym  # noqa: F401
    from dije_gym import LABEL_DISTRACTOR, LABEL_ROBOT
    from dije_gym.baselines import MotorBabbling
    from dije_gym.estimator import DenseJacobianEstimator
    from dije_gym.flow import make_flow
    from dije_gym.self_recognition import MotionGate, SelfRecognizer, motion_magnitude_label

    cv2.setNumThreads(1)
    env = gym.make("DIJE/Reach-v0", distractor=distractor, max_episode_steps=None)
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    policy = MotorBabbling(env, seed=seed, speed=babble_speed, spread=babble_spread)
    backends = {name: make_flow(name, u.ground_truth) for name in flows}
    nj = len(u.active_joints)
    kwargs = estimator_kwargs or {}
    configs = [(f, t) for f in flows for t in transports]
    estimators = {c: DenseJacobianEstimator(u.height, u.width, nj, transport=c[1], **kwargs) for c in configs}
    recognizers = {c: SelfRecognizer(seed=seed) for c in configs}
    gates = {c: MotionGate(**(gate_kwargs or {})) for c in configs}
    series: dict = {f"{f}/{t}": {m: [] for m in ("frame", *METRICS)} for f, t in configs}
    baseline: dict = {f: {"frame": [], "iou": []} for f in flows}
    overlap_frames: list[int] = []
    frames = int(round(seconds * u.metadata["render_fps"]))
    kernel = np.ones((7, 7), np.uint8)
    writer = None
    previous = obs["image"]
    for k in range(1, frames + 1):
        obs, *_ = env.step(policy.act(obs))
        gt = u.ground_truth()
        moving = (gt.labels == LABEL_ROBOT) & (np.linalg.norm(gt.jacobian, axis=(-2, -1)) > 1.0)
        person = gt.labels == LABEL_DISTRACTOR
        measure = k % every == 0 or k == frames
        if measure:
            near_arm = cv2.dilate(moving.astype(np.uint8), kernel).astype(bool)
            if (near_arm & person).any():
                overlap_frames.append(k)
        for name, backend in backends.items():
            flow = backend(previous, obs["image"])
            if measure:
                mm = motion_magnitude_label(flow).astype(bool)
                baseline[name]["frame"].append(k)
                baseline[name]["iou"].append(_iou(mm, moving))
            for transport in transports:
                c = (name, transport)
                J = estimators[c].step(flow, obs["joint_delta"])
                raw = recognizers[c].update(J)
                gated = gates[c].update(raw, flow, estimators[c].innovation).astype(bool)
                label = raw.astype(bool)
                if measure:
                    s = series[f"{name}/{transport}"]
                    s["frame"].append(k)
                    s["j_error"].append(_j_error(J, gt.jacobian, moving))
                    for suffix, lab in (("", label), ("_gated", gated)):
                        s["iou" + suffix].append(_iou(lab, moving))
                        s["leak" + suffix].append(float((lab & person).sum() / max(person.sum(), 1)))
                if record is not None and c == (flows[0], transports[0]):
                    from dije_gym.baselines.process_figure import process_frame

                    frame = process_frame(obs["image"], flow, J, recognizers[c], gated)
                    if writer is None:
                        import imageio.v2 as imageio

                        writer = imageio.get_writer(record.with_suffix(".mp4"), fps=30, macro_block_size=1)
                    writer.append_data(frame)
                    if k == frames:
                        import imageio.v2 as imageio

                        imageio.imwrite(record.with_suffix(".png"), frame)
        previous = obs["image"]
    if writer is not None:
        writer.close()
    env.close()
    return {
        "seed": seed,
        "distractor": distractor,
        "series": series,
        "baseline": baseline,
        "overlap_frames": overlap_frames,
    }


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else float("nan")


def _j_error(J: np.ndarray, J_gt: np.ndarray, mask: np.ndarray) -> float:
    if not mask.any():
        return float("nan")
    gt = J_gt[mask]
    return float(np.median(np.linalg.norm(J[mask] - gt, axis=(1, 2)) / np.linalg.norm(gt, axis=(1, 2))))


def bench_estimator(
    seeds: int = 5,
    distractors: tuple[str, ...] = ("none", "walk", "chair"),
    seconds: float = 20.0,
    out_dir: str | Path = "outputs/bench_estimator",
    workers: int = 2,
    flows: tuple[str, ...] = FLOW_ORDER,
    transports: tuple[str, ...] = TRANSPORT_ORDER,
    estimator_kwargs: dict | None = None,
    babble_speed: float = BABBLE_SPEED,
    babble_spread: float = BABBLE_SPREAD,
    gate_kwargs: dict | None = None,
) -> list[dict]:
    jobs = [
        {
            "seed": s,
            "distractor": d,
            "seconds": seconds,
            "flows": flows,
            "transports": transports,
            "estimator_kwargs": estimator_kwargs,
            "babble_speed": babble_speed,
            "babble_spread": babble_spread,
            "gate_kwargs": gate_kwargs,
        }
        for d in distractors
        for s in range(seeds)
    ]
    return run_jobs(run_episode, jobs, workers, out_dir, "bench estimator")


def record_process_figure(
    out_dir: str | Path,
    distractor: str = "chair",
    seed: int = 0,
    flow: str = "dis_medium",
    transport: str = "fixed_point",
    seconds: float = 20.0,
    estimator_kwargs: dict | None = None,
    babble_speed: float = BABBLE_SPEED,
    babble_spread: float = BABBLE_SPREAD,
) -> Path:
    """One episode of one configuration, written as the paper's process figure (PNG + MP4)."""
    path = Path(out_dir) / f"process_{distractor}_{flow}_{transport}"
    run_episode(
        seed,
        distractor,
        seconds,
        (flow,),
        (transport,),
        estimator_kwargs=estimator_kwargs,
        record=path,
        babble_speed=babble_speed,
        babble_spread=babble_spread,
    )
    return path


def plot_j_error(results: list[dict], path: str | Path) -> None:
    """Median J error vs time, mean over seeds, one panel per distractor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    distractors = sorted({r["distractor"] for r in results}, key=["none", "walk", "chair", "wave"].index)
    fig, axes = plt.subplots(
        1, len(distractors), figsize=(5 * len(distractors), 4), sharey=True, squeeze=False
    )
    for ax, distractor in zip(axes[0], distractors, strict=True):
        runs = [r for r in results if r["distractor"] == distractor]
        for key in runs[0]["series"]:
            frames = np.asarray(runs[0]["series"][key]["frame"]) / 30.0
            values = np.nanmean([r["series"][key]["j_error"] for r in runs], axis=0)
            style = "-" if key.startswith("gt") else "--" if key.startswith("dis") else ":"
            ax.plot(frames, values, style, label=key)
        ax.set_title(f"distractor = {distractor}")
        ax.set_xlabel("time (s)")
        ax.set_ylim(0, 1.0)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("median |J - J_gt| / |J_gt|, moving robot pixels")
    axes[0][-1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _mean_over(frames: list[int], values: list[float], keep) -> float:
    chosen = [v for f, v in zip(frames, values, strict=True) if keep(f)]
    return float(np.nanmean(chosen)) if chosen and not np.all(np.isnan(chosen)) else float("nan")


def _spread(values: list[float]) -> tuple[float, float]:
    values = np.asarray(values, float)
    if np.all(np.isnan(values)):
        return float("nan"), float("nan")
    return float(np.nanmean(values)), float(np.nanstd(values))


def summarize(results: list[dict], last_seconds: float = 5.0) -> list[dict]:
    """Per distractor and configuration, mean +- std over seeds of each metric averaged over
    the measurements of the last ``last_seconds``; the IoUs also over the overlap frames
    among them (the person's image touching the moving arm)."""
    rows = []
    distractors = sorted({r["distractor"] for r in results}, key=["none", "walk", "chair", "wave"].index)
    for distractor in distractors:
        runs = [r for r in results if r["distractor"] == distractor]
        for key in runs[0]["series"]:
            flow = key.split("/")[0]
            names = (*METRICS, "iou_overlap", "iou_gated_overlap", "baseline_iou", "baseline_iou_overlap")
            per_seed: dict[str, list[float]] = {m: [] for m in names}
            for r in runs:
                s, b = r["series"][key], r["baseline"][flow]
                start = max(s["frame"]) - 30 * last_seconds
                overlap = set(r["overlap_frames"])

                def tail(f, start=start):
                    return f > start

                def tail_overlap(f, start=start, overlap=overlap):
                    return f > start and f in overlap

                for metric in METRICS:
                    per_seed[metric].append(_mean_over(s["frame"], s[metric], tail))
                for metric in ("iou", "iou_gated"):
                    per_seed[metric + "_overlap"].append(_mean_over(s["frame"], s[metric], tail_overlap))
                per_seed["baseline_iou"].append(_mean_over(b["frame"], b["iou"], tail))
                per_seed["baseline_iou_overlap"].append(_mean_over(b["frame"], b["iou"], tail_overlap))
            rows.append(
                {"distractor": distractor, "config": key, **{m: _spread(v) for m, v in per_seed.items()}}
            )
    return rows


def format_summary(rows: list[dict]) -> str:
    lines = [
        "| distractor | flow / transport | median J rel. error | self IoU | self IoU, overlap frames | "
        "person labelled self | gated: self IoU | gated: IoU, overlap frames | gated: person labelled self | "
        "motion-magnitude IoU | motion-magnitude IoU, overlap frames |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    metrics = (
        "j_error",
        "iou",
        "iou_overlap",
        "leak",
        "iou_gated",
        "iou_gated_overlap",
        "leak_gated",
        "baseline_iou",
        "baseline_iou_overlap",
    )
    for r in rows:
        cells = ["-" if np.isnan(r[m][0]) else f"{r[m][0]:.2f} +- {r[m][1]:.2f}" for m in metrics]
        lines.append(f"| {r['distractor']} | {r['config']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
