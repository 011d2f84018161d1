"""The ``dije-gym`` command (also ``python -m dije_gym``)."""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
from pathlib import Path


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def _machine() -> str:
    """CPU model and core count, for the benchmark tables."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            names = [line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")]
        model = names[0] if names else model
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def _positive_float(text: str) -> float:
    value = float(text)
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dije-gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="render Reach with a distractor and its ground truth to MP4 + PNG")
    demo.add_argument("--out", default="outputs", help="output folder (default: outputs)")
    demo.add_argument("--distractor", default="walk", help="none, walk, chair or wave (default: walk)")
    demo.add_argument(
        "--seconds", type=_positive_float, default=10.0, help="length of the video (default: 10)"
    )
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--width", type=_positive_int, default=320)
    demo.add_argument("--height", type=_positive_int, default=240)

    bench = sub.add_parser("bench", help="benchmarks; prints Markdown tables for the README")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    env = bench_sub.add_parser("env", help="env steps/s vs Gymnasium's Reacher-v5, ground-truth time")
    env.add_argument("--steps", type=_positive_int, default=1000)
    env.add_argument("--width", type=_positive_int, default=320)
    env.add_argument("--height", type=_positive_int, default=240)
    env.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    speed = bench_sub.add_parser(
        "estimator-speed", help="estimator step vs the numpy reference over sizes and joint counts"
    )
    speed.add_argument(
        "--transport",
        default="fixed_point",
        help="transport mode of the size x Nj grid (default: fixed_point)",
    )
    speed.add_argument("--repeats", type=_positive_int, default=30, help="steps a median is taken over (30)")
    speed.add_argument(
        "--runs",
        type=_positive_int,
        default=3,
        help="passes over the table; each row keeps its best median (3)",
    )
    est = bench_sub.add_parser(
        "estimator", help="DIJE vs ground truth on Reach under motion families: J error, self IoU, leak-out"
    )
    est.add_argument("--seeds", type=_positive_int, default=10)
    est.add_argument("--first-seed", type=int, default=0, help="seeds run from here (0)")
    est.add_argument("--seconds", type=_positive_float, default=20.0, help="seconds of motion (20)")
    est.add_argument("--still-seconds", type=float, default=2.0, help="seconds of stillness after it (2)")
    est.add_argument(
        "--measure-from", type=float, default=10.0, help="metrics averaged from this second to the stop (10)"
    )
    est.add_argument(
        "--motions",
        default="babble,sines,ou,servo,fast",
        help="comma-separated motion families (babble, sines, ou, servo, fast) or package.module:factory",
    )
    est.add_argument("--distractors", default="walk,chair")
    est.add_argument("--flows", default="dis_medium,gt")
    est.add_argument(
        "--configs",
        default="dije,fixed_point,paper",
        help="comma-separated configurations (dije, fixed_point, hybrid_consistency, "
        "fixed_point_evidence, paper, paper_observed)",
    )
    est.add_argument("--workers", type=_positive_int, default=2)
    est.add_argument("--out", default="outputs/bench_estimator")
    est.add_argument("--q", type=_positive_float, default=None, help="estimator q, (px/rad)^2 per frame")
    est.add_argument("--r", type=_positive_float, default=None, help="estimator r, px^2")
    est.add_argument("--p0", type=_positive_float, default=None, help="estimator p0, (px/rad)^2")
    est.add_argument("--p-max", type=_positive_float, default=None, help="estimator p_max, (px/rad)^2")
    est.add_argument(
        "--fixed-point-iterations",
        type=_positive_int,
        default=None,
        help="iterations of the fixed-point (and hybrid) transport",
    )
    est.add_argument("--gate-ratio", type=_positive_float, default=None, help="MotionGate ratio")
    est.add_argument("--gate-alpha", type=_positive_float, default=None, help="MotionGate alpha, in (0, 1]")
    est.add_argument("--no-transport-p", action="store_true", help="leave p in place (transport_p=False)")
    est.add_argument("--no-figure", action="store_true", help="skip the process figure episode")
    vac = bench_sub.add_parser(
        "vacuum-resistance", help="the vacuum cleaner's resistance forwards vs sideways (N s/m)"
    )
    vac.add_argument("--force", type=_positive_float, default=2.0, help="push, N")
    servo = bench_sub.add_parser("servo", help="servo controllers x distractors x tasks: success, tracking")
    servo.add_argument("--tasks", default="reach,rake,vacuum", help="comma-separated: reach, rake, vacuum")
    servo.add_argument("--controllers", default="dije,oracle,broyden,sparse_kf,random")
    servo.add_argument("--distractors", default="none,walk,chair")
    servo.add_argument("--seeds", type=_positive_int, default=10)
    servo.add_argument("--flow", default="dis", help="flow backend of DIJEWrapper (default: dis)")
    servo.add_argument("--frames", type=_positive_int, default=600)
    servo.add_argument("--workers", type=_positive_int, default=2)
    servo.add_argument("--out", default="outputs/bench_servo")
    servo.add_argument("--no-video", action="store_true", help="skip the recorded DIJE episode")
    servo.add_argument(
        "--servo-kwargs", type=json.loads, default=None, help="JSON for the servos, e.g. '{\"period\": 7}'"
    )
    rl = bench_sub.add_parser("rl", help="SB3 agents (trained where missing) beside the scripted servos")
    rl.add_argument(
        "--runs", default=None, help="comma-separated task/algo/obs/steps (default: the README's grid)"
    )
    rl.add_argument("--seeds", type=_positive_int, default=1)
    rl.add_argument("--out", default="runs", help="run folders; summary.md and learning_curves_<task>.png")
    rl.add_argument("--workers", type=_positive_int, default=2)
    rl.add_argument("--episodes", type=_positive_int, default=10, help="evaluation episodes per model")
    rl.add_argument("--frames", type=_positive_int, default=200, help="frames per evaluation episode")
    rl.add_argument("--distractor", default="walk")
    train = sub.add_parser("train", help="train an SB3 agent (PPO, SAC, TD3) on a task and observation set")
    train.add_argument("--task", default="reach", help="reach, rake or vacuum (default: reach)")
    train.add_argument("--algo", default="sac", help="ppo, sac or td3 (default: sac)")
    train.add_argument("--obs", default="dije", help="privileged, dije or dije_maps (default: dije)")
    train.add_argument("--steps", type=_positive_int, default=50_000)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--n-envs", type=_positive_int, default=1, help="parallel envs (SubprocVecEnv when > 1)"
    )
    train.add_argument("--distractor", default="walk")
    train.add_argument("--out", default="runs", help="run folder: model, checkpoints, TensorBoard logs")
    train.add_argument("--hyperparams", type=json.loads, default=None, help="JSON overrides of the defaults")
    train.add_argument("--episode-frames", type=_positive_int, default=200, help="training episode length")
    train.add_argument(
        "--task-kwargs", type=json.loads, default=None, help="JSON for gym.make, e.g. '{\"success_px\": 8}'"
    )
    train.add_argument("--eval-every", type=_positive_int, default=2000, help="env steps between evaluations")
    train.add_argument("--eval-episodes", type=_positive_int, default=5, help="episodes an evaluation")
    evaluate = sub.add_parser(
        "eval", help="evaluate a saved agent (or a scripted servo): a row in the servo benchmark's columns"
    )
    evaluate.add_argument("model", nargs="?", help="model.zip written by dije-gym train")
    evaluate.add_argument(
        "--scripted",
        help="instead of a model: a scripted controller (dije, oracle, broyden, sparse_kf, random)",
    )
    evaluate.add_argument("--task", default="reach", help="the scripted controller's task (default: reach)")
    evaluate.add_argument("--episodes", type=_positive_int, default=10)
    evaluate.add_argument("--distractor", default="walk")
    evaluate.add_argument("--frames", type=_positive_int, default=200)
    curves = sub.add_parser(
        "curves", help="learning curves (success rate vs env steps) of training runs as PNG"
    )
    curves.add_argument("runs", nargs="+", help="run folders written by dije-gym train")
    curves.add_argument("--out", default="outputs/learning_curves.png")
    curves.add_argument(
        "--reference", action="append", default=[], help="NAME=RATE, a dashed line (e.g. 'DIJE servo=0.9')"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "demo":
        from dije_gym.demo import run_demo

        video, png = run_demo(args.out, args.distractor, args.seconds, args.seed, args.width, args.height)
        print(f"wrote {video}\nwrote {png}")
    elif args.command == "bench" and args.bench == "env":
        from dije_gym.baselines.bench_env import bench_env, format_rows

        rows = bench_env(args.steps, args.width, args.height, one_core=not args.all_cores)
        pinned = "all cores" if args.all_cores else "pinned to one core"
        print(f"machine: {_machine()}; {pinned}; Python {platform.python_version()}")
        print(format_rows(rows))
    elif args.command == "bench" and args.bench == "estimator-speed":
        from dije_gym.baselines.bench_estimator_speed import (
            bench_assignment,
            bench_estimator_speed,
            bench_transports,
            format_rows,
            format_transports,
        )

        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        rows = bench_estimator_speed(args.transport, args.repeats, runs=args.runs)
        print(
            f"machine: {_machine()}; pinned to one core; transport={args.transport}; each row the best of "
            f"{args.runs} passes of {args.repeats}-step medians"
        )
        print(format_rows(rows, bench_assignment(args.repeats)))
        print()
        print(format_transports(bench_transports(args.repeats, runs=args.runs)))
    elif args.command == "bench" and args.bench == "estimator":
        from dije_gym.baselines.bench_estimator import (
            CONFIGS,
            bench_estimator,
            format_summary,
            plot_over_time,
            record_process_figure,
            summarize,
        )
        from dije_gym.baselines.motions import resolve_motion

        motions = tuple(args.motions.split(","))
        configs = tuple(args.configs.split(","))
        for motion in motions:
            try:
                resolve_motion(motion)
            except ValueError as err:
                parser.error(str(err))
        unknown = [c for c in configs if c not in CONFIGS]
        if unknown:
            parser.error(f"unknown configurations {unknown}; valid: {', '.join(CONFIGS)}")
        kwargs = {
            k: getattr(args, k)
            for k in ("q", "r", "p0", "p_max", "fixed_point_iterations")
            if getattr(args, k) is not None
        }
        if args.no_transport_p:
            kwargs["transport_p"] = False
        gate = {
            k: getattr(args, f"gate_{k}")
            for k in ("ratio", "alpha")
            if getattr(args, f"gate_{k}") is not None
        }
        results = bench_estimator(
            args.seeds,
            tuple(args.distractors.split(",")),
            motions,
            args.seconds,
            args.still_seconds,
            args.out,
            args.workers,
            tuple(args.flows.split(",")),
            configs,
            kwargs or None,
            gate or None,
            args.first_seed,
        )
        plot_over_time(results, Path(args.out) / "estimator_over_time.png")
        figure = None
        if not args.no_figure:
            figure = record_process_figure(args.out, motion=motions[0], seconds=args.seconds)
        table = format_summary(summarize(results, args.measure_from))
        (Path(args.out) / "summary.md").write_text(table + "\n")
        params = (
            ", ".join(f"{k}={v}" if isinstance(v, bool) else f"{k}={v:g}" for k, v in kwargs.items())
            or "each configuration's own estimator parameters"
        ) + "".join(f", gate {k}={v:g}" for k, v in gate.items())
        seeds = f"seeds {args.first_seed}-{args.first_seed + args.seeds - 1}"
        print(
            f"machine: {_machine()}; {seeds}; {args.seconds:g} s of motion then {args.still_seconds:g} s "
            f"still; metrics from {args.measure_from:g} s to the stop, mean (worst seed); {params}"
        )
        print(table)
        print(
            f"wrote {Path(args.out) / 'estimator_over_time.png'}"
            + (f", {figure}.png, {figure}.mp4" if figure else "")
        )
    elif args.command == "bench" and args.bench == "vacuum-resistance":
        from dije_gym.baselines.bench_vacuum import measure_resistance

        r = measure_resistance(args.force)
        print(f"machine: {_machine()}; push {args.force:g} N for 1 s, speed over the last 0.5 s")
        print("| direction | speed m/s | resistance N s/m |\n|---|---|---|")
        for name in ("forward", "sideways"):
            print(f"| {name} | {r[name + '_speed']:.4f} | {r[name + '_resistance']:.1f} |")
        print(f"ratio sideways / forward: {r['ratio']:.0f}")
    elif args.command == "bench" and args.bench == "servo":
        from dije_gym.baselines.bench_servo import bench_servo, format_summary, record_servo, summarize

        results = bench_servo(
            tuple(args.controllers.split(",")),
            tuple(args.distractors.split(",")),
            args.seeds,
            args.flow,
            args.workers,
            args.out,
            args.frames,
            args.servo_kwargs,
            tuple(args.tasks.split(",")),
        )
        table = format_summary(summarize(results))
        (Path(args.out) / "summary.md").write_text(table + "\n")
        extra = f"; servo_kwargs={args.servo_kwargs}" if args.servo_kwargs else ""
        print(f"machine: {_machine()}; {args.seeds} seeds, {args.frames} frames, flow={args.flow}{extra}")
        print(table)
        if not args.no_video:
            for task in args.tasks.split(","):
                video = record_servo(args.out, flow=args.flow, task=task)
                print(f"wrote {video}.mp4, {video}.png")
    elif args.command == "bench" and args.bench == "rl":
        from dije_gym.baselines.bench_rl import DEFAULT_RUNS, bench_rl, format_table, plot_task

        runs = DEFAULT_RUNS if args.runs is None else tuple(args.runs.split(","))
        results = bench_rl(
            runs, args.seeds, args.out, args.workers, args.episodes, args.distractor, args.frames
        )
        lines = [f"machine: {_machine()}; evaluation: {args.episodes} episodes of {args.frames} frames, "]
        lines[0] += f"{args.distractor}; training: one core a run, seeds as in the table"
        for task in dict.fromkeys(r["task"] for r in results):
            png = Path(args.out) / f"learning_curves_{task}.png"
            plot_task(results, task, png)
            lines += ["", f"### {task}", "", format_table(results, task), "", f"curves: {png}"]
        (Path(args.out) / "summary.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
    elif args.command == "train":
        from dije_gym.baselines.train import train

        path = train(
            args.task,
            args.algo,
            args.obs,
            args.steps,
            args.seed,
            args.out,
            args.n_envs,
            args.distractor,
            overrides=args.hyperparams,
            max_episode_steps=args.episode_frames,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            task_kwargs=args.task_kwargs,
        )
        print(f"wrote {path}; TensorBoard: tensorboard --logdir {path.parent / 'tb'}")
    elif args.command == "eval":
        from dije_gym.baselines.train import evaluate, evaluate_scripted

        if (args.model is None) == (args.scripted is None):
            raise SystemExit("dije-gym eval: give either MODEL or --scripted CONTROLLER")
        if args.scripted is not None:
            r = evaluate_scripted(args.scripted, args.task, args.episodes, args.distractor, args.frames)
            agent = f"scripted {r['algo']} servo"
        else:
            r = evaluate(args.model, args.episodes, args.distractor, args.frames)
            agent = f"{r['algo']} on {r['obs_set']} (seed {r['seed']})"
        print(f"machine: {_machine()}; {r['episodes']} episodes of {args.frames} frames, {args.distractor}")
        print(
            "| task | agent | trained steps | first target reached | median frames to first success | "
            "median final error px |"
        )
        print("|---|---|---|---|---|---|")
        first = "-" if math.isnan(r["median_first_success"]) else f"{r['median_first_success']:.0f}"
        print(
            f"| {r['task']} | {agent} | {r['steps']} | "
            f"{r['success_rate']:.0%} | {first} | {r['median_final_px']:.1f} |"
        )
    elif args.command == "curves":
        from dije_gym.baselines.train import plot_learning_curves

        references = {}
        for item in args.reference:
            name, _, rate = item.rpartition("=")
            if not name:
                raise SystemExit(f"--reference must be NAME=RATE, got {item!r}")
            references[name] = float(rate)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        plot_learning_curves(args.runs, args.out, references)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
