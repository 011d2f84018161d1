"""``dije-gym bench estimator``: DIJE measured against the exact ground truth on Reach, under
many motions of the arm.

Each job is one episode of one motion family (``dije_gym.baselines.controllers.motions``: babbling, sines,
an Ornstein-Uhlenbeck walk, the DIJE servo's own reaching, full-speed babbling, or a user's
policy), one distractor and one seed: ``seconds`` of motion, then ``still_seconds`` with the
arm holding still. Every frame each flow backend computes the flow once and feeds one
estimator + self-recognizer per configuration (``CONFIGS``: all see the same frames). Every
``every`` frames, against the ground truth:

- J error: median over the moving-robot mask (robot pixels with |J_gt|_F > 1 px/rad) of
  |J_est - J_gt|_F / |J_gt|_F;
- self IoU: the configuration's self label against the moving-robot mask, on frames where
  that mask holds a pixel (``dije_gym.baselines.metrics.iou``);
- px labelled with the arm out of view: on frames where it holds none, the pixels labelled
  self (all of them false);
- person labelled self: the share of the person's pixels labelled self;
- the motion-magnitude baseline's IoU (|flow| > 0.5 px), per flow backend (with the still
  test, as the default pipeline sees it).

The summary averages each metric over the frames from ``measure_from`` s to the end of the
motion, per seed, then gives the mean and the worst seed; the stillness columns compare the
IoU over the last second of motion with the IoU over the last second of stillness.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dije_gym.baselines.bench.jobs import run_jobs
from dije_gym.baselines.metrics import iou, j_error, moving_mask, stray_pixels
from dije_gym.flow import REFUTE_BOX

# Named configurations: transport, estimator and recognizer arguments, the motion gate (True, a
# dict of MotionGate's arguments, or False), the working resolution's cell size (``scale``, 1
# where absent; DIJEWrapper's ``scale``) and the flow's still test (``still_test``, on where
# absent; ``still_box``, its window; ``refute_box``, the refute test's; ``source_test``, on
# where absent in a configuration with its own (guided or refuting) backend, ``source_stayed``
# its relative bound; ``dije_gym.flow``).
# The defaults of DenseJacobianEstimator, SelfRecognizer and DIJEWrapper; the dije_* rows
# below are they with one thing changed.
_DEFAULTS: dict[str, Any] = {
    "transport": "hybrid",
    "estimator": {},
    "recognizer": {},
    "gate": True,
    "guided": True,
    "refute_box": REFUTE_BOX,
}


def _without(config: dict[str, Any], *keys: str) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in keys}


CONFIGS: dict[str, dict[str, Any]] = {
    "dije": _DEFAULTS,
    # the defaults with DIS alone, not also started from the predicted flow on fast frames
    "dije_unguided": _without(_DEFAULTS, "guided"),
    # the defaults with the evidence record decaying while the joints move (docs/estimator.md)
    "dije_decay": {**_DEFAULTS, "estimator": {"evidence_decay": 0.2}},
    # the defaults with a self pixel's own record at least 20 px^2 (docs/estimator.md)
    "dije_min_evidence": {**_DEFAULTS, "recognizer": {"min_evidence": 20.0}},
    # the defaults with refuted records gaining only from a change of the flow J predicts
    "dije_refuted": {**_DEFAULTS, "estimator": {"refuted_evidence": 10.0}},
    # the defaults with a contradicted record bounded like any other (the earlier rule)
    "dije_uncontradicted": {**_DEFAULTS, "estimator": {"contradicted_evidence": 0.0}},
    # the defaults with a reversal of a smaller predicted motion (0.5 px a frame) contradicting J
    "dije_contradicted_small": {**_DEFAULTS, "estimator": {"contradicted_motion": 0.25}},
    # the defaults with a leading edge's record carrying its source's deficit (the earlier
    # default, carry_deficit=True)
    "dije_deficit_carried": {**_DEFAULTS, "estimator": {"carry_deficit": True}},
    # the defaults with Algorithm 2 weighing every confirmed pixel's J in full
    "dije_edge_forgiven_full": {**_DEFAULTS, "recognizer": {"confirmed_in_full": True}},
    # the defaults with each pixel's full Nj x Nj covariance of J (recursive least squares)
    "dije_full_cov": {**_DEFAULTS, "estimator": {"covariance": "full"}},
    # the defaults with the paper's rule for content entering the view (before version 0.4)
    "dije_enter_prior": {**_DEFAULTS, "estimator": {"entering": "prior"}},
    # the defaults with the still test on a 3 x 3 window
    "dije_box3": {**_DEFAULTS, "still_box": 3},
    # the defaults without the refute test (before it was one of them)
    "dije_no_refute": _without(_DEFAULTS, "refute_box"),
    # the defaults without the source test (before commit 8e4b80f): the wake behind a limb stays
    "dije_no_source": {**_DEFAULTS, "source_test": False},
    # the defaults with the source test's relative bound: the source stayed where its own change
    # is below 1 (0.5) times the flow's warp residual at the pixel (a swaying person's wake)
    "dije_source_stayed": {**_DEFAULTS, "source_stayed": 1.0},
    "dije_source_stayed_half": {**_DEFAULTS, "source_stayed": 0.5},
    # the defaults with the source test's absolute bound alone (before it had the relative one)
    "dije_source_absolute": {**_DEFAULTS, "source_stayed": 0.0},
    # the defaults with the motion gate judging on its averages alone (before version 0.4)
    "dije_gate_avg": {**_DEFAULTS, "gate": {"moving_now": False}},
    # the defaults with the motion gate letting the prediction miss up to half of the motion
    # energy instead of a quarter (docs/estimator.md#the-motion-gates-ratio)
    "dije_gate_half": {**_DEFAULTS, "gate": {"ratio": 0.5}},
    # the same on 2 x 2 cells, unguided, without the source test: a quarter of the pixels (the
    # RL envs' pipeline)
    "dije_half": {**_without(_DEFAULTS, "guided", "refute_box"), "scale": 2},
    # with the source test: DIJEWrapper(scale=2, flow_kwargs={"guided": False})
    # (docs/bench_estimator_half_source.md)
    "dije_half_source": {**_without(_DEFAULTS, "guided", "refute_box"), "scale": 2, "source_test": True},
    # with the refute test too (its window one cell): measured worse, off at scale 2
    "dije_half_tests": {**_without(_DEFAULTS, "guided"), "scale": 2, "source_test": True},
    # the defaults without the flow's still test (and so without the refute test, which needs it)
    "dije_raw_flow": {**_without(_DEFAULTS, "refute_box"), "still_test": False},
    # the defaults before the hybrid transport and the evidence evaluation (version 0.1.0)
    "fixed_point": {
        "transport": "fixed_point",
        "estimator": {"entering": "prior"},
        "recognizer": {"evaluation": "consistency"},
        "gate": True,
        "still_test": False,
    },
    # ablations: each of the two changes alone
    "hybrid_consistency": {
        "transport": "hybrid",
        "estimator": {},
        "recognizer": {"evaluation": "consistency"},
        "gate": True,
    },
    "fixed_point_evidence": {"transport": "fixed_point", "estimator": {}, "recognizer": {}, "gate": True},
    # the paper: eq. (10) with a slow filter (q = 10, r = 1), Algorithms 1 and 2 alone
    "paper": {
        "transport": "predicted",
        "estimator": {"q": 10.0, "r": 1.0, "entering": "prior"},
        "recognizer": {"evaluation": "consistency"},
        "gate": False,
        "still_test": False,
    },
    # the paper's naive eq. (9), which it shows leaking onto moving background
    "paper_observed": {
        "transport": "observed",
        "estimator": {"q": 10.0, "r": 1.0, "entering": "prior"},
        "recognizer": {"evaluation": "consistency"},
        "gate": False,
        "still_test": False,
    },
}
DEFAULT_CONFIGS = ("dije", "fixed_point", "paper")
FLOW_ORDER = ("dis_medium", "gt")
METRICS = ("j_error", "iou", "stray", "leak")
# The servo family reaches for a new target every 3 s.
SERVO_RETARGET = 90


def _flow_variant(config: str) -> tuple[int, bool, int]:
    """(cell size, still test, its window) of a configuration's flow."""
    from dije_gym.flow import STILL_BOX

    config = CONFIGS[config]
    return config.get("scale", 1), config.get("still_test", True), config.get("still_box", STILL_BOX)


def estimator_episode(
    seed: int,
    distractor: str,
    motion: str | Callable[..., Any] = "babble",
    seconds: float = 20.0,
    still_seconds: float = 2.0,
    flows: tuple[str, ...] = FLOW_ORDER,
    configs: tuple[str, ...] = DEFAULT_CONFIGS,
    every: int = 15,
    estimator_kwargs: dict | None = None,
    motion_kwargs: dict | None = None,
    gate_kwargs: dict | None = None,
    record: Path | None = None,
    dis_settings: dict | None = None,
) -> dict:
    """One episode; returns time series per ``flow/config`` and the baseline's per flow.
    ``estimator_kwargs`` and ``gate_kwargs`` override every configuration's; ``dis_settings``
    every DIS flow's parameters (``dije_gym.flow.OpenCVFlow``)."""
    import cv2
    import gymnasium as gym

    import dije_gym
    from dije_gym import LABEL_DISTRACTOR
    from dije_gym.baselines.controllers.motions import WRAPPED_MOTIONS, make_motion
    from dije_gym.estimator import DenseJacobianEstimator
    from dije_gym.flow import DIS_BACKENDS, STILL_BOX, make_flow, to_grey
    from dije_gym.resolution import downsample_flow, downsample_image, grid_kwargs, upsample
    from dije_gym.self_recognition import MotionGate, SelfRecognizer, motion_magnitude_label

    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        raise ValueError(f"unknown configurations {unknown}; valid: {', '.join(CONFIGS)}")
    cv2.setNumThreads(1)
    env = gym.make(
        "DIJE/Reach-v0", distractor=distractor, max_episode_steps=None, retarget_every=SERVO_RETARGET
    )
    if motion in WRAPPED_MOTIONS:
        env = dije_gym.DIJEWrapper(env)
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    policy = make_motion(motion, env, seed, **(motion_kwargs or {}))
    policy.reset()
    # One flow backend per flow, cell size and still test the configurations ask for, neither
    # guided nor refuting nor testing sources (a configuration that judges the flow by its
    # prediction gets its own, and the source test with it).
    default = (1, True, STILL_BOX)  # the camera's pixels, with the still test
    variants = sorted({_flow_variant(c) for c in configs} | {default})
    backends = {
        (name, v): make_flow(
            name,
            u.ground_truth,
            v[0],
            v[1],
            dis_settings if name in DIS_BACKENDS else None,
            v[2],
            False,
            0,
            False,
        )
        for name in flows
        for v in variants
    }
    nj = len(u.active_joints)
    keys = [(f, c) for f in flows for c in configs]
    # The guided (DIS) and refuting (any OpenCV flow) configurations' own backends: each judges
    # the flow against its own estimator's prediction.
    guided = {}
    for f, c in keys:
        is_guided = bool(CONFIGS[c].get("guided")) and f in DIS_BACKENDS
        refute_box = CONFIGS[c].get("refute_box", 0) if f != "gt" else 0
        own_source = CONFIGS[c].get("source_test") is True and f != "gt"
        if is_guided or refute_box or own_source:
            cell, still_test, still_box = _flow_variant(c)
            if cell != 1 and is_guided:
                raise ValueError(f"configuration {c!r}: a guided flow is measured at the camera's pixels")
            settings = dis_settings if f in DIS_BACKENDS else None
            source_test = CONFIGS[c].get("source_test", True) and still_test
            guided[f, c] = make_flow(
                f,
                None,
                cell,
                still_test,
                settings,
                still_box,
                is_guided,
                refute_box,
                source_test,
                CONFIGS[c].get("source_stayed") if source_test else 0.0,
            )
    estimators, recognizers, gates = {}, {}, {}
    for key in keys:
        config = CONFIGS[key[1]]
        cell = config.get("scale", 1)
        kwargs = grid_kwargs(
            DenseJacobianEstimator, {**config["estimator"], **(estimator_kwargs or {})}, cell
        )
        estimators[key] = DenseJacobianEstimator(
            u.height // cell, u.width // cell, nj, transport=config["transport"], **kwargs
        )
        recognizers[key] = SelfRecognizer(
            seed=seed, **grid_kwargs(SelfRecognizer, config["recognizer"], cell)
        )
        gate = config["gate"]
        gates[key] = (
            MotionGate(**{**(gate if isinstance(gate, dict) else {}), **(gate_kwargs or {})})
            if gate
            else None
        )
    series: dict = {f"{f}/{c}": {m: [] for m in ("frame", *METRICS)} for f, c in keys}
    baseline: dict = {f: {"frame": [], "iou": []} for f in flows}
    fps = u.metadata["render_fps"]
    moving_frames = int(round(seconds * fps))
    frames = moving_frames + int(round(still_seconds * fps))
    still = np.zeros(env.action_space.shape, env.action_space.dtype)
    writer = None
    previous = obs["image"]
    for k in range(1, frames + 1):
        obs, *_ = env.step(policy.act(obs) if k <= moving_frames else still)
        # every frame from the last second of motion on: the stillness columns compare means
        # over a second of a label that varies with the motion's phase
        measure = k % every == 0 or k > moving_frames - fps
        if measure:
            gt = u.ground_truth()
            moving = moving_mask(gt)
            person = gt.labels == LABEL_DISTRACTOR
        for name in flows:
            flows_at = {default: backends[name, default](previous, obs["image"])}  # once each
            if measure:
                baseline[name]["frame"].append(k)
                magnitude = motion_magnitude_label(flows_at[default]).astype(bool)
                baseline[name]["iou"].append(iou(magnitude, moving))
            for config in configs:
                key = (name, config)
                variant = _flow_variant(config)
                cell = variant[0]
                if key in guided:  # its own flow, judged against its own estimator's prediction
                    pair = (previous, obs["image"])
                    if cell != 1:  # grey, then averaged: as DIJEWrapper does
                        pair = tuple(downsample_image(to_grey(f), cell) for f in pair)
                    flows_at[key] = guided[key](*pair, estimators[key].predict_flow(obs["joint_delta"]))
                    variant = key
                elif variant not in flows_at:
                    flows_at[variant] = (
                        downsample_flow(flows_at[default], cell)
                        if name == "gt"
                        else backends[name, variant](  # grey, then averaged: as DIJEWrapper does
                            downsample_image(to_grey(previous), cell),
                            downsample_image(to_grey(obs["image"]), cell),
                        )
                    )
                flow = flows_at[variant]
                est = estimators[key]
                # the source test's mask of the backend that gave this flow, where it has one
                backend = guided.get(key) or backends.get((name, variant))
                J = est.step(flow, obs["joint_delta"], getattr(backend, "unsourced", None))
                label = recognizers[key].update(J, est.evidence)
                if gates[key] is not None:
                    label = gates[key].update(label, flow, est.innovation)
                label = label.astype(bool)
                if measure:
                    s = series[f"{name}/{config}"]
                    s["frame"].append(k)
                    # measured at the camera's pixels: a cell's value over its pixels
                    s["j_error"].append(j_error(upsample(J * np.float32(cell), cell), gt.jacobian, moving))
                    label = upsample(label, cell)
                    s["iou"].append(iou(label, moving))
                    s["stray"].append(stray_pixels(label, moving))
                    s["leak"].append(float((label & person).sum() / max(person.sum(), 1)))
                if record is not None and key == keys[0]:
                    writer = _record_frame(
                        record,
                        writer,
                        obs["image"],
                        flow,
                        J,
                        recognizers[key],
                        label,
                        est.evidence,
                        k,
                        frames,
                    )
        previous = obs["image"]
    if writer is not None:
        writer.close()
    env.close()
    return {
        "seed": seed,
        "distractor": distractor,
        "motion": motion if isinstance(motion, str) else getattr(motion, "__name__", "custom"),
        "moving_frames": moving_frames,
        "fps": fps,
        "every": every,
        "series": series,
        "baseline": baseline,
    }


def _record_frame(record: Path, writer, image, flow, J, recognizer, label, evidence, k: int, frames: int):
    import imageio.v2 as imageio

    from dije_gym.baselines.bench.process_figure import process_frame

    frame = process_frame(image, flow, J, recognizer, label, evidence)
    if writer is None:
        writer = imageio.get_writer(record.with_suffix(".mp4"), fps=30, macro_block_size=1)
    writer.append_data(frame)
    if k == frames:
        imageio.imwrite(record.with_suffix(".png"), frame)
    return writer


def bench_estimator(
    seeds: int = 10,
    distractors: tuple[str, ...] = ("walk", "chair"),
    motions: tuple[str, ...] = ("babble", "sines", "ou", "servo", "fast"),
    seconds: float = 20.0,
    still_seconds: float = 2.0,
    out_dir: str | Path = "outputs/bench_estimator",
    workers: int = 2,
    flows: tuple[str, ...] = FLOW_ORDER,
    configs: tuple[str, ...] = DEFAULT_CONFIGS,
    estimator_kwargs: dict | None = None,
    gate_kwargs: dict | None = None,
    first_seed: int = 0,
    motion_kwargs: dict[str, dict] | None = None,
    dis_settings: dict | None = None,
) -> list[dict]:
    """Every motion x distractor x seed (seeds ``first_seed`` ..) as parallel jobs;
    ``motion_kwargs`` maps a motion to its parameters (``motions`` module); ``dis_settings``
    set the DIS flows' parameters."""
    jobs = [
        {
            "seed": s,
            "distractor": d,
            "motion": m,
            "seconds": seconds,
            "still_seconds": still_seconds,
            "flows": flows,
            "configs": configs,
            "estimator_kwargs": estimator_kwargs,
            "gate_kwargs": gate_kwargs,
            "motion_kwargs": (motion_kwargs or {}).get(m),
            # only when given: the jobs of sweeps without it keep their resume keys
            **({"dis_settings": dis_settings} if dis_settings else {}),
        }
        for m in motions
        for d in distractors
        for s in range(first_seed, first_seed + seeds)
    ]
    return run_jobs(estimator_episode, jobs, workers, out_dir, "bench estimator")


def record_process_figure(
    out_dir: str | Path,
    distractor: str = "chair",
    seed: int = 0,
    motion: str = "babble",
    flow: str = "dis_medium",
    config: str = "dije",
    seconds: float = 20.0,
    motion_kwargs: dict | None = None,
) -> Path:
    """One episode of one configuration, written as the paper's process figure (PNG + MP4):
    by default the paper's (babbling, the seated person, DIS medium, the defaults);
    ``motion_kwargs`` the motion's parameters."""
    if CONFIGS[config].get("scale", 1) != 1:
        raise ValueError(f"the process figure shows the camera's pixels; {config!r} works on coarser cells")
    # a user's "package.module:factory" motion makes a file name too
    name = "".join(c if c.isalnum() or c in "-_" else "_" for c in str(motion))
    path = Path(out_dir) / f"process_{name}_{distractor}_{flow}_{config}"
    estimator_episode(
        seed, distractor, motion, seconds, 0.0, (flow,), (config,), motion_kwargs=motion_kwargs, record=path
    )
    return path


def _families(results: list[dict]) -> list[str]:
    return list(dict.fromkeys(r["motion"] for r in results))


def plot_over_time(results: list[dict], path: str | Path) -> None:
    """J error and self IoU over time, mean over seeds and distractors, one column per motion."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    families = _families(results)
    fig, axes = plt.subplots(2, len(families), figsize=(4 * len(families), 6.5), sharey="row", squeeze=False)
    for col, family in enumerate(families):
        runs = [r for r in results if r["motion"] == family]
        for key in runs[0]["series"]:
            frames = np.asarray(runs[0]["series"][key]["frame"]) / runs[0]["fps"]
            style = "-" if key.startswith("gt") else "--"
            for row, metric in enumerate(("j_error", "iou")):
                values = np.nanmean([r["series"][key][metric] for r in runs], axis=0)
                axes[row][col].plot(frames, values, style, label=key)
        for row in range(2):
            ax = axes[row][col]
            ax.axvline(runs[0]["moving_frames"] / runs[0]["fps"], color="grey", lw=0.8, ls=":")
            ax.set_ylim(0, 1.0)
            ax.grid(alpha=0.3)
        axes[0][col].set_title(f"motion = {family}")
        axes[1][col].set_xlabel("time (s); dotted: the arm stops")
    axes[0][0].set_ylabel("median |J - J_gt| / |J_gt|")
    axes[1][0].set_ylabel("self IoU (moving robot)")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _window_mean(frames: list[int], values: list[float], start: float, end: float) -> float:
    chosen = [v for f, v in zip(frames, values, strict=True) if start < f <= end]
    return float(np.nanmean(chosen)) if chosen and not np.all(np.isnan(chosen)) else float("nan")


def summarize(results: list[dict], measure_from: float = 10.0) -> list[dict]:
    """Per motion, distractor and configuration: each metric averaged per seed over the frames
    from ``measure_from`` s to the end of the motion (every ``every``-th), then the mean and the
    worst seed over seeds; the IoU over the last second of motion against the first and the
    last second of stillness (every frame)."""
    rows = []
    for family in _families(results):
        for distractor in dict.fromkeys(r["distractor"] for r in results if r["motion"] == family):
            runs = [r for r in results if r["motion"] == family and r["distractor"] == distractor]
            for key in runs[0]["series"]:
                per_seed: dict[str, list[float]] = {
                    m: [] for m in (*METRICS, "before", "first", "after", "baseline")
                }
                for r in runs:
                    s, fps, end = r["series"][key], r["fps"], r["moving_frames"]
                    last = max(s["frame"])
                    grid = [f % r.get("every", 1) == 0 for f in s["frame"]]  # the regular samples
                    frames = [f for f, g in zip(s["frame"], grid, strict=True) if g]
                    for metric in METRICS:
                        # results written before a metric existed lack its series
                        series = s.get(metric, [float("nan")] * len(grid))
                        values = [v for v, g in zip(series, grid, strict=True) if g]
                        per_seed[metric].append(_window_mean(frames, values, measure_from * fps, end))
                    per_seed["before"].append(_window_mean(s["frame"], s["iou"], end - fps, end))
                    for name, start in (("first", end), ("after", last - fps)):
                        per_seed[name].append(
                            _window_mean(s["frame"], s["iou"], start, start + fps)
                            if last > end
                            else float("nan")
                        )
                    b = r["baseline"][key.split("/")[0]]
                    grid = [f % r.get("every", 1) == 0 for f in b["frame"]]
                    per_seed["baseline"].append(
                        _window_mean(
                            [f for f, g in zip(b["frame"], grid, strict=True) if g],
                            [v for v, g in zip(b["iou"], grid, strict=True) if g],
                            measure_from * fps,
                            end,
                        )
                    )
                values = {m: np.asarray(v, float) for m, v in per_seed.items()}
                rows.append(
                    {
                        "motion": family,
                        "distractor": distractor,
                        "config": key,
                        "seeds": len(runs),
                        **{m: _mean_worst(values[m], worst_is_max=m != "iou") for m in METRICS},
                        "still_dip": _mean_worst(values["before"] - values["first"], worst_is_max=True),
                        "still_drop": _mean_worst(values["before"] - values["after"], worst_is_max=True),
                        "baseline": _mean_worst(values["baseline"], worst_is_max=False),
                    }
                )
    return rows


def _mean_worst(values: np.ndarray, worst_is_max: bool) -> tuple[float, float]:
    if np.all(np.isnan(values)):
        return float("nan"), float("nan")
    worst = np.nanmax(values) if worst_is_max else np.nanmin(values)
    return float(np.nanmean(values)), float(worst)


def format_summary(rows: list[dict], still_seconds: float = 2.0) -> str:
    """A Markdown table: mean (worst seed) of each metric; ``still_seconds``, the runs' stillness
    (the last column of the drops is its last second)."""
    lines = [
        "| motion | distractor | flow / configuration | seeds | median J rel. error | self IoU | "
        "px labelled, arm out of view | person labelled self | IoU drop, first s still | "
        f"IoU drop after {still_seconds:g} s still | motion-magnitude IoU |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = []
        for m in (*METRICS, "still_dip", "still_drop", "baseline"):
            mean, worst = r[m]
            if np.isnan(mean):
                cells.append("-")
            else:  # a pixel count in whole pixels
                cells.append(f"{mean:.0f} ({worst:.0f})" if m == "stray" else f"{mean:.2f} ({worst:.2f})")
        lines.append(
            f"| {r['motion']} | {r['distractor']} | {r['config']} | {r['seeds']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)
