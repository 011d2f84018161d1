"""The ``dije-gym`` command (also ``python -m dije_gym``).

Every (sub)command is one handler ``(args) -> exit status``, registered on its parser with
``set_defaults(handler=...)``. Arguments are checked in two steps before anything is written:
argparse's types and choices (every name argument, every comma-separated list, every output
path), then the handler's checks of what argparse cannot see (a model file that must exist,
JSON keys, combinations of options). Heavy modules (mujoco, torch, SB3, the benchmarks) are
imported inside the handlers, so ``dije-gym --help`` starts fast and works without them.

A user error (a bad argument, a missing file, a missing optional extra) prints one line
``dije-gym: error: ...`` on stderr and exits with status 2; anything else is a bug and keeps
its traceback.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import json
import math
import os
import platform
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NoReturn

PROG = "dije-gym"
RL_EXTRA = 'pip install "dije_gym[rl]"'
# The top-level modules of the ``rl`` extra: an ImportError of one of them is a missing extra.
RL_MODULES = ("stable_baselines3", "torch", "tensorboard")
# Literal copies, equal to dije_gym.envs.distractor.DISTRACTOR_MODES and
# dije_gym.estimator.TRANSPORTS (tests/test_cli.py checks): importing the first loads mujoco
# and picks an OpenGL backend (which fails on a bad MUJOCO_GL), the second loads numba; --help
# should neither wait for them nor fail on them.
DISTRACTORS = ("none", "walk", "chair", "wave")
TRANSPORTS = ("hybrid", "fixed_point", "predicted", "observed", "none")
# Set to see the traceback of a ValueError or FileNotFoundError that turns out to be a bug.
TRACEBACK_VARIABLE = "DIJE_GYM_TRACEBACK"


class UserError(Exception):
    """A mistake in the command's arguments or inputs: one line on stderr, exit status 2.

    ``prog`` starts the line (``dije-gym train`` for argparse's errors, which are about that
    subcommand's options)."""

    def __init__(self, message: str, prog: str = PROG) -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """argparse without its usage block on errors: one line a mistake, raised to ``main``."""

    def error(self, message: str) -> NoReturn:
        raise UserError(message, self.prog)


# --- argparse types ---------------------------------------------------------------------------


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _checked(
    parse: Callable[[str], Any], ok: Callable[[Any], bool], requirement: str
) -> Callable[[str], Any]:
    """An argparse type: ``parse(text)``, refused unless ``ok`` ("must be <requirement>")."""

    def convert(text: str) -> Any:
        value = parse(text)
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {requirement}, got {text}")
        return value

    return convert


_positive_int = _checked(_integer, lambda v: v >= 1, "a positive integer")
_non_negative_int = _checked(_integer, lambda v: v >= 0, "a non-negative integer")  # a seed
_positive_float = _checked(_number, lambda v: v > 0, "a positive finite number")
_non_negative_float = _checked(_number, lambda v: v >= 0, "a non-negative finite number")
_fraction = _checked(_number, lambda v: 0 < v <= 1, "in (0, 1]")


def _json_object(text: str) -> dict[str, Any]:
    """argparse type: a JSON object (``'{"gain": 0.5}'``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"not valid JSON ({err}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object {{...}}, got {text!r}")
    return value


def _split(text: str, what: str) -> tuple[str, ...]:
    items = tuple(item.strip() for item in text.split(","))
    if not all(items):
        raise argparse.ArgumentTypeError(f"an empty {what} in the comma-separated list {text!r}")
    twice = sorted({item for item in items if items.count(item) > 1})
    if twice:
        raise argparse.ArgumentTypeError(f"{what} {', '.join(map(repr, twice))} listed twice in {text!r}")
    return items


def name_list(valid: Iterable[str], what: str) -> Callable[[str], tuple[str, ...]]:
    """An argparse type for a comma-separated list of names (``reach,rake``): the tuple of the
    names, each checked against ``valid``; an unknown, empty or repeated item is an
    ``argparse.ArgumentTypeError`` that names the valid choices."""
    valid = tuple(valid)

    def parse(text: str) -> tuple[str, ...]:
        items = _split(text, what)
        unknown = [item for item in items if item not in valid]
        if unknown:
            raise argparse.ArgumentTypeError(
                f"unknown {what} {', '.join(map(repr, unknown))}; valid: {', '.join(valid)}"
            )
        return items

    parse.__name__ = f"{what} list"  # argparse names the type in some of its messages
    return parse


def _motion_list(text: str) -> tuple[str, ...]:
    """argparse type: comma-separated motion families or ``package.module:factory``."""
    from dije_gym.baselines.controllers.motions import MOTIONS, resolve_motion

    items = _split(text, "motion")
    for item in items:
        if item not in MOTIONS and ":" not in item:
            raise argparse.ArgumentTypeError(
                f"unknown motion {item!r}; valid: {', '.join(MOTIONS)} or package.module:factory"
            )
        try:
            resolve_motion(item)  # imports a user's factory now, not in a worker at the first job
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    return items


def _run_list(text: str) -> tuple[str, ...]:
    """argparse type: comma-separated ``task/algo/obs/steps[/seeds]`` runs of ``bench rl``."""
    from dije_gym.baselines.bench.rl import RunSpec

    items = _split(text, "run")
    for item in items:
        try:
            RunSpec.parse(item)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    return items


def _ray_address(text: str) -> str:
    """argparse type of ``--ray``: ``auto`` or a cluster's ``HOST:PORT`` (``ray://HOST:PORT``
    through Ray Client)."""
    host, _, port = text.removeprefix("ray://").rpartition(":")
    if text != "auto" and not (host and port.isdigit()):
        raise argparse.ArgumentTypeError(f"must be auto or a Ray cluster's HOST:PORT, got {text!r}")
    return text


def _check_writable(path: Path) -> None:
    """Raise unless ``path`` (a folder that may not exist yet) can be created and written in."""
    ancestor = path
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise argparse.ArgumentTypeError(f"{ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write in {ancestor}")


def _out_dir(text: str) -> Path:
    """argparse type: an output folder, checked but not created."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} exists and is not a folder")
    _check_writable(path)
    return path


def _out_file(text: str) -> Path:
    """argparse type: an output file (its missing parent folders are created when it is written)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, not a file")
    _check_writable(path.parent)
    return path


def _reference(text: str) -> tuple[str, float]:
    """argparse type: ``NAME=RATE``, a success rate in [0, 1]."""
    name, _, rate = text.rpartition("=")
    if not name:
        raise argparse.ArgumentTypeError(f"must be NAME=RATE (e.g. 'DIJE servo=0.9'), got {text!r}")
    value = _number(rate)
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"the rate of {name!r} must be a success rate in [0, 1], got {rate}")
    return name, value


# --- checks of what argparse cannot see ----------------------------------------------------------


def _init_parameters(cls: type) -> set[str]:
    """The keyword arguments ``cls(...)`` takes, following ``**kwargs`` up the MRO."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = inspect.signature(vars(klass)["__init__"]).parameters.values()
        names |= {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names - {"self", "env", "seed"}


def _check_servo_kwargs(controllers: tuple[str, ...], servo_kwargs: dict[str, Any] | None) -> None:
    """Every key of ``--servo-kwargs`` is an argument of every servo listed (``random`` gets none)."""
    from dije_gym.baselines.controllers import CONTROLLERS

    for name in controllers:
        if name == "random" or not servo_kwargs:
            continue
        accepted = _init_parameters(CONTROLLERS[name])
        unknown = sorted(set(servo_kwargs) - accepted)
        if unknown:
            raise UserError(
                f"--servo-kwargs {unknown} are not arguments of the {name} servo; "
                f"valid: {', '.join(sorted(accepted))}"
            )


def _check_wrapper_kwargs(wrapper_kwargs: dict[str, Any] | None) -> None:
    """Every key of ``--wrapper-kwargs`` is a ``DIJEWrapper`` argument (``--flow`` gives the
    flow), before any job runs."""
    from dije_gym.wrapper import DIJEWrapper

    accepted = _init_parameters(DIJEWrapper) - {"flow"}
    unknown = sorted(set(wrapper_kwargs or {}) - accepted)
    if unknown:
        hint = " (give the flow with --flow)" if "flow" in unknown else ""
        raise UserError(
            f"--wrapper-kwargs {unknown} are not DIJEWrapper arguments{hint}; "
            f"valid: {', '.join(sorted(accepted))}"
        )


def _check_hyperparams(algo: str, overrides: dict[str, Any] | None) -> None:
    """Every key of ``--hyperparams`` is an argument of the SB3 model (before a run folder exists)."""
    import stable_baselines3 as sb3

    # train() passes these itself; an override would be a second value for them.
    reserved = {"policy", "env", "seed", "tensorboard_log", "verbose"}
    parameters = inspect.signature(getattr(sb3, algo.upper())).parameters
    accepted = {p for p in parameters if not p.startswith("_")} - reserved
    if "action_noise" in accepted:
        accepted.add("noise_std")  # train() turns it into the Gaussian action noise
    unknown = sorted(set(overrides or {}) - accepted)
    if unknown:
        raise UserError(
            f"--hyperparams {unknown} are not arguments of {algo}; valid: {', '.join(sorted(accepted))}"
        )


def _check_task_kwargs(task: str, distractor: str, task_kwargs: dict[str, Any] | None) -> None:
    """``--task-kwargs`` make a valid task config (names and values), without building an env."""
    import importlib

    from dije_gym.baselines.rl.observations import TASK_KWARGS
    from dije_gym.tasks import ENTRY_POINTS, task_id

    task_kwargs = task_kwargs or {}
    for key, option in (("distractor", "--distractor"), ("max_episode_steps", "--episode-frames")):
        if key in task_kwargs:
            raise UserError(f"set {key} with {option}, not in --task-kwargs")
    module, _, name = ENTRY_POINTS[task_id(task)].partition(":")
    env_class = getattr(importlib.import_module(module), name)
    try:
        env_class.default_config.configure(**{**TASK_KWARGS, **task_kwargs, "distractor": distractor})
    except ValueError as err:
        raise UserError(f"--task-kwargs: {err}") from None


def _import_rl(*modules: str) -> None:
    """Import the RL extra's ``modules`` now: a missing one fails before anything is written."""
    import importlib

    for module in modules:
        importlib.import_module(module)


def _on_ray_if_asked(handler: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """A sweep's handler, its jobs on Ray where ``--ray`` asks (``jobs.sweep_backend``); a missing
    Ray is a user error before anything runs."""

    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        from dije_gym.baselines.bench.jobs import RAY_EXTRA, sweep_backend

        if args.ray is not None:
            try:
                import ray  # noqa: F401
            except ImportError:
                raise UserError(f"--ray needs the Ray extra: {RAY_EXTRA}") from None
        with sweep_backend(args.ray):
            return handler(args)

    return run


def _setup(text: str) -> str:
    """A benchmark's setup line in a report, after the stamp."""
    return f"Setup: {text}."


# --- handlers -----------------------------------------------------------------------------------


def _demo(args: argparse.Namespace) -> int:
    """``dije-gym demo``."""
    from dije_gym.baselines.bench.demo import run_demo

    # no --seed: run_demo's default seed, the one its docs show
    seed = {} if args.seed is None else {"seed": args.seed}
    video, png = run_demo(
        args.out, args.distractor, args.seconds, width=args.width, height=args.height, **seed
    )
    print(f"wrote {video}\nwrote {png}")
    return 0


def _bench_env(args: argparse.Namespace) -> int:
    """``dije-gym bench env``."""
    from dije_gym.baselines.bench.env import bench_env, format_rows, format_stages
    from dije_gym.baselines.bench.report import machine, write_report

    rows = bench_env(args.steps, args.width, args.height, one_core=not args.all_cores)
    setup = f"{'all cores' if args.all_cores else 'pinned to one core'}; Python {platform.python_version()}"
    table = "\n\n".join(filter(None, (format_rows(rows), format_stages(rows))))
    print(f"machine: {machine()}; {setup}")
    print(table)
    if args.doc:
        write_report(args.doc, "Env steps per second", f"{_setup(setup)}\n\n{table}", args.argv)
    return 0


def _bench_flow(args: argparse.Namespace) -> int:
    """``dije-gym bench flow``."""
    from dije_gym.baselines.bench.flow import SETTLE_FRAMES, bench_flow, format_rows
    from dije_gym.baselines.bench.report import machine, write_report

    if args.frames <= SETTLE_FRAMES:
        raise UserError(f"--frames must exceed the {SETTLE_FRAMES} settling frames the bench leaves out")

    variants = None if args.variants is None else tuple(v.strip() for v in args.variants.split(";"))
    rows = bench_flow(args.seeds, args.frames, args.scale, variants)
    setup = (
        f"pinned to one core; Reach, walking person; seeds 0-{args.seeds - 1}, one episode of random "
        f"actions and one of babbling each, {args.frames} frames; {rows[0]['pairs']} frame pairs; "
        f"grid {320 // args.scale}x{240 // args.scale} (scale {args.scale}); still test on, guided "
        f"run off; end-point errors in px of the camera's frame"
    )
    table = format_rows(rows)
    print(f"machine: {machine()}; {setup}\n\n{table}")
    if args.doc:
        write_report(args.doc, "Flow cost and accuracy", f"{_setup(setup)}\n\n{table}", args.argv)
    return 0


def _bench_scaling(args: argparse.Namespace) -> int:
    """``dije-gym bench scaling``."""
    from dije_gym.baselines.bench.report import machine, write_report
    from dije_gym.baselines.bench.scaling import bench_scaling, format_rows

    table = format_rows(bench_scaling(args.steps, args.width, args.height))
    setup = f"{args.steps} vector steps a setting, {args.width}x{args.height}, random actions"
    print(f"machine: {machine()}; {setup}")
    print(table)
    if args.doc:
        write_report(args.doc, "Vector env scaling", f"{_setup(setup)}\n\n{table}", args.argv)
    return 0


def _bench_estimator_speed(args: argparse.Namespace) -> int:
    """``dije-gym bench estimator-speed``."""
    from dije_gym.baselines.bench.estimator_speed import (
        bench_assignment,
        bench_estimator_speed,
        bench_transports,
        format_rows,
        format_transports,
    )
    from dije_gym.baselines.bench.report import machine, write_report

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    rows = bench_estimator_speed(args.transport, args.repeats, runs=args.runs)
    setup = (
        f"pinned to one core; transport={args.transport}; each row the best of "
        f"{args.runs} passes of {args.repeats}-step medians (the numpy reference: of 3-step medians)"
    )
    tables = (
        format_rows(rows, bench_assignment(args.repeats))
        + "\n\n"
        + format_transports(bench_transports(args.repeats, runs=args.runs))
    )
    print(f"machine: {machine()}; {setup}\n\n{tables}")
    if args.doc:
        write_report(args.doc, "Estimator step time", f"{_setup(setup)}\n\n{tables}", args.argv)
    return 0


@_on_ray_if_asked
def _bench_estimator(args: argparse.Namespace) -> int:
    """``dije-gym bench estimator``."""
    if not 0 <= args.measure_from < args.seconds:
        raise UserError(
            f"--measure-from {args.measure_from:g} must be in [0, --seconds {args.seconds:g}): "
            "the metrics are averaged from it to the end of the motion"
        )
    if 0 < args.still_seconds < 1:
        raise UserError(
            f"--still-seconds {args.still_seconds:g} must be 0 (no stillness) or at least 1: the "
            "stillness columns compare its first and last second with the last second of motion"
        )
    stray = sorted(set(args.motion_kwargs or {}) - set(args.motions))
    if stray:
        raise UserError(
            f"--motion-kwargs for motions not in --motions: {stray}; --motions: {', '.join(args.motions)}"
        )
    flat = sorted(m for m, params in (args.motion_kwargs or {}).items() if not isinstance(params, dict))
    if flat:
        raise UserError(f"--motion-kwargs: the parameters of {flat} must be JSON objects {{name: value}}")
    from dije_gym.flow import DIS_BACKENDS, check_dis_settings

    if args.dis_settings:
        try:
            check_dis_settings(args.dis_settings)
        except ValueError as err:
            raise UserError(f"--dis-settings: {err}") from None
        if not set(args.flows) & set(DIS_BACKENDS):
            raise UserError(f"--dis-settings needs a DIS flow in --flows ({', '.join(DIS_BACKENDS)})")

    from dije_gym.baselines.bench.estimator import (
        bench_estimator,
        format_summary,
        plot_over_time,
        record_process_figure,
        summarize,
    )
    from dije_gym.baselines.bench.report import machine, stamp, write_report

    kwargs = {
        k: getattr(args, k)
        for k in ("q", "r", "p0", "p_max", "fixed_point_iterations")
        if getattr(args, k) is not None
    }
    if args.no_transport_p:
        kwargs["transport_p"] = False
    gate = {
        k: getattr(args, f"gate_{k}") for k in ("ratio", "alpha") if getattr(args, f"gate_{k}") is not None
    }
    results = bench_estimator(
        args.seeds,
        args.distractors,
        args.motions,
        args.seconds,
        args.still_seconds,
        args.out,
        args.workers,
        args.flows,
        args.configs,
        kwargs or None,
        gate or None,
        args.first_seed,
        args.motion_kwargs,
        args.dis_settings,
    )
    plot_over_time(results, args.out / "estimator_over_time.png")
    figure = None
    if not args.no_figure:
        first = args.motions[0]
        figure = record_process_figure(
            args.out, motion=first, seconds=args.seconds, motion_kwargs=(args.motion_kwargs or {}).get(first)
        )
    table = format_summary(summarize(results, args.measure_from), args.still_seconds)
    (args.out / "summary.md").write_text(f"{stamp(args.argv)}\n\n{table}\n")
    params = (
        ", ".join(f"{k}={v}" if isinstance(v, bool) else f"{k}={v:g}" for k, v in kwargs.items())
        or "each configuration's own estimator parameters"
    ) + "".join(f", gate {k}={v:g}" for k, v in gate.items())
    seeds = f"seeds {args.first_seed}-{args.first_seed + args.seeds - 1}"
    if args.motion_kwargs:
        seeds += f"; motion parameters {json.dumps(args.motion_kwargs)}"
    if args.dis_settings:
        seeds += f"; DIS settings {json.dumps(args.dis_settings)}"
    setup = (
        f"{seeds}; {args.seconds:g} s of motion then {args.still_seconds:g} s still; metrics from "
        f"{args.measure_from:g} s to the stop, mean (worst seed); {params}"
    )
    print(f"machine: {machine()}; {setup}")
    print(table)
    if args.doc:
        write_report(args.doc, "DIJE against the ground truth", f"{_setup(setup)}\n\n{table}", args.argv)
    print(
        f"wrote {args.out / 'estimator_over_time.png'}" + (f", {figure}.png, {figure}.mp4" if figure else "")
    )
    return 0


def _bench_vacuum(args: argparse.Namespace) -> int:
    """``dije-gym bench vacuum-resistance``."""
    from dije_gym.baselines.bench.report import machine, write_report
    from dije_gym.baselines.bench.vacuum import measure_resistance

    r = measure_resistance(args.force)
    setup = f"push {args.force:g} N for 1 s, speed over the last 0.5 s"
    lines = ["| direction | speed m/s | resistance N s/m |", "|---|---|---|"]
    lines += [
        f"| {name} | {r[name + '_speed']:.4f} | {r[name + '_resistance']:.1f} |"
        for name in ("forward", "sideways")
    ]
    table = "\n".join(lines) + f"\nratio sideways / forward: {r['ratio']:.0f}"
    print(f"machine: {machine()}; {setup}")
    print(table)
    if args.doc:
        write_report(args.doc, "Vacuum cleaner resistance", f"{_setup(setup)}\n\n{table}", args.argv)
    return 0


@_on_ray_if_asked
def _bench_servo(args: argparse.Namespace) -> int:
    """``dije-gym bench servo``."""
    _check_servo_kwargs(args.controllers, args.servo_kwargs)
    _check_wrapper_kwargs(args.wrapper_kwargs)
    if args.tools == "family" and tuple(args.tasks) != ("reach",):
        raise UserError("--tools family holds each generated tool on the reach task: add --tasks reach")

    from dije_gym.baselines.bench.report import machine, write_report
    from dije_gym.baselines.bench.servo import bench_servo, format_summary, record_servo, summarize

    results = bench_servo(
        args.controllers,
        args.distractors,
        args.seeds,
        args.flow,
        args.workers,
        args.out,
        args.frames,
        args.servo_kwargs,
        args.tasks,
        args.tools,
        args.n_tools,
        args.first_seed,
        args.family_seed,
        args.wrapper_kwargs,
    )
    table = format_summary(summarize(results))
    extra = f"; servo_kwargs={args.servo_kwargs}" if args.servo_kwargs else ""
    extra += f"; wrapper_kwargs={args.wrapper_kwargs}" if args.wrapper_kwargs else ""
    if args.tools == "family":
        extra += (
            f"; {args.n_tools} generated tools (dije_gym.envs.tools.tool_family, seeds from "
            f"{args.family_seed}) on reach"
        )
    seeds = f"seeds {args.first_seed}..{args.first_seed + args.seeds - 1}"
    setup = f"{seeds}, {args.frames} frames, flow={args.flow}{extra}"
    (args.out / "summary.md").write_text(f"machine: {machine()}; {setup}\n\n{table}\n")
    print(f"machine: {machine()}; {setup}")
    print(table)
    if args.doc:
        write_report(args.doc, "Servo benchmark", f"{_setup(setup)}\n\n{table}", args.argv)
    if not args.no_video and args.tools == "shipped":
        for task in args.tasks:
            video = record_servo(
                args.out,
                flow=args.flow,
                task=task,
                wrapper_kwargs=args.wrapper_kwargs,
                controller_kwargs=args.servo_kwargs,
                frames=args.frames,
            )
            print(f"wrote {video}.mp4, {video}.png")
    return 0


@_on_ray_if_asked
def _bench_rl(args: argparse.Namespace) -> int:
    """``dije-gym bench rl``."""
    _import_rl("stable_baselines3", "torch", "tensorboard")  # the workers need them all

    from dije_gym.baselines.bench.report import machine, write_report
    from dije_gym.baselines.bench.rl import DEFAULT_RUNS, bench_rl, format_table, plot_task

    runs = DEFAULT_RUNS if args.runs is None else args.runs
    results = bench_rl(runs, args.seeds, args.out, args.workers, args.episodes, args.distractor, args.frames)
    setup = (
        f"evaluation: {args.episodes} episodes of {args.frames} frames, {args.distractor}; "
        "training: one core a run, seeds as in the table"
    )
    sections = []
    for task in dict.fromkeys(r["task"] for r in results):
        png = args.out / f"learning_curves_{task}.png"
        plot_task(results, task, png)
        sections += ["", f"### {task}", "", format_table(results, task), "", f"curves: {png}"]
    text = "\n".join([f"machine: {machine()}; {setup}", *sections])
    (args.out / "summary.md").write_text(text + "\n")
    print(text)
    if args.doc:
        write_report(
            args.doc, "RL agents beside the scripted servos", "\n".join([_setup(setup), *sections]), args.argv
        )
    return 0


def _train(args: argparse.Namespace) -> int:
    """``dije-gym train``."""
    # The SB3 model only imports tensorboard in learn(), after the run folder exists.
    _import_rl("stable_baselines3", "torch", "tensorboard")
    _check_hyperparams(args.algo, args.hyperparams)
    _check_task_kwargs(args.task, args.distractor, args.task_kwargs)

    from dije_gym.baselines.rl.train import train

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
    return 0


def _eval(args: argparse.Namespace) -> int:
    """``dije-gym eval``."""
    if (args.model is None) == (args.scripted is None):
        raise UserError("give either MODEL or --scripted CONTROLLER")

    from dije_gym.baselines.bench.report import machine
    from dije_gym.baselines.rl.train import evaluate, evaluate_scripted

    if args.scripted is not None:
        r = evaluate_scripted(args.scripted, args.task, args.episodes, args.distractor, args.frames)
        agent = f"scripted {r['algo']} servo"
    else:
        model = Path(args.model)
        if not model.is_file():
            raise UserError(f"no model file {model} (dije-gym train writes RUN/model.zip)")
        if not (model.parent / "config.json").is_file():
            raise UserError(f"no config.json beside {model}: the run's settings, written by dije-gym train")
        _import_rl("stable_baselines3", "torch")
        r = evaluate(model, args.episodes, args.distractor, args.frames)
        agent = f"{r['algo']} on {r['obs_set']} (seed {r['seed']})"
    print(f"machine: {machine()}; {r['episodes']} episodes of {args.frames} frames, {args.distractor}")
    print(
        "| task | agent | trained steps | first target reached | median frames to first success | "
        "median final error px |"
    )
    print("|---|---|---|---|---|---|")
    first = "-" if math.isnan(r["median_first_success"]) else f"{r['median_first_success']:.0f}"
    trained = r.get("timesteps", r["steps"])  # runs saved before it was recorded: the budget
    print(
        f"| {r['task']} | {agent} | {trained} | {r['success_rate']:.0%} | {first} | "
        f"{r['median_final_px']:.1f} |"
    )
    return 0


def _curves(args: argparse.Namespace) -> int:
    """``dije-gym curves``."""
    from dije_gym.baselines.rl.train import eval_curve, learning_curve, plot_learning_curves

    for run in args.runs:
        if not Path(run).is_dir():
            raise UserError(f"no run folder {run}")
        if not (eval_curve(run)[0].size or learning_curve(run)[0].size):
            raise UserError(
                f"the run {run} has no learning curve yet "
                "(neither eval/evaluations.npz nor monitor/*.monitor.csv)"
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot_learning_curves(args.runs, args.out, dict(args.reference))
    print(f"wrote {args.out}")
    return 0


# --- the parser ----------------------------------------------------------------------------------


def _add_doc(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--doc",
        type=_out_file,
        default=None,
        metavar="PATH",
        help="also write the table(s) to this Markdown file, stamped with the command, commit and machine",
    )


def _add_ray(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--ray",
        type=_ray_address,
        default=None,
        metavar="auto|ADDRESS",
        help="run the jobs on Ray: auto (RAY_ADDRESS, else the cluster started on this machine, else a "
        "new local instance) or a cluster's HOST:PORT (default: --workers local processes); "
        "docs/performance.md",
    )


def _add_name_list(
    parser: argparse.ArgumentParser, flag: str, valid: Iterable[str], what: str, default: str
) -> None:
    """A comma-separated option of names from ``valid``, each checked (``name_list``)."""
    valid = tuple(valid)
    parser.add_argument(
        flag,
        type=name_list(valid, what),
        default=default,
        help=f"comma-separated: {', '.join(valid)} (default: {default})",
    )


def _add_bench_parsers(sub: argparse._SubParsersAction, names: dict[str, tuple[str, ...]]) -> None:
    env = sub.add_parser("env", help="env steps/s vs Gymnasium's Reacher-v5, ground-truth time")
    env.add_argument("--steps", type=_positive_int, default=1000)
    env.add_argument("--width", type=_positive_int, default=320)
    env.add_argument("--height", type=_positive_int, default=240)
    env.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    _add_doc(env)
    env.set_defaults(handler=_bench_env)

    scaling = sub.add_parser("scaling", help="vector env steps/s (sync, async) against the number of envs")
    scaling.add_argument("--steps", type=_positive_int, default=200)
    scaling.add_argument("--width", type=_positive_int, default=320)
    scaling.add_argument("--height", type=_positive_int, default=240)
    _add_doc(scaling)
    scaling.set_defaults(handler=_bench_scaling)

    flow = sub.add_parser(
        "flow", help="DIS presets and settings: ms a frame and error against the exact flow"
    )
    flow.add_argument("--seeds", type=_positive_int, default=2, help="seeds; two episodes each (2)")
    flow.add_argument("--frames", type=_positive_int, default=200, help="frames an episode (200)")
    flow.add_argument("--scale", type=_positive_int, default=2, help="working grid's cell size, px (2)")
    flow.add_argument("--variants", default=None, help="';'-separated names of bench.flow.VARIANTS (all)")
    _add_doc(flow)
    flow.set_defaults(handler=_bench_flow)

    speed = sub.add_parser(
        "estimator-speed", help="estimator step vs the numpy reference over sizes and joint counts"
    )
    speed.add_argument(
        "--transport",
        choices=TRANSPORTS,
        default="hybrid",
        help="transport mode of the size x Nj grid (hybrid)",
    )
    speed.add_argument("--repeats", type=_positive_int, default=30, help="steps a median is taken over (30)")
    speed.add_argument(
        "--runs",
        type=_positive_int,
        default=3,
        help="passes over the table; each row keeps its best median (3)",
    )
    _add_doc(speed)
    speed.set_defaults(handler=_bench_estimator_speed)

    est = sub.add_parser(
        "estimator", help="DIJE vs ground truth on Reach under motion families: J error, self IoU, leak-out"
    )
    est.add_argument("--seeds", type=_positive_int, default=10)
    est.add_argument("--first-seed", type=_non_negative_int, default=0, help="seeds run from here (0)")
    est.add_argument("--seconds", type=_positive_float, default=20.0, help="seconds of motion (20)")
    est.add_argument(
        "--still-seconds", type=_non_negative_float, default=2.0, help="seconds of stillness after it (2)"
    )
    est.add_argument(
        "--measure-from",
        type=_non_negative_float,
        default=10.0,
        help="metrics averaged from this second to the stop (10)",
    )
    est.add_argument(
        "--motions",
        type=_motion_list,
        default="babble,sines,ou,servo,fast",
        help=f"comma-separated motion families ({', '.join(names['motions'])}) or package.module:factory",
    )
    est.add_argument(
        "--motion-kwargs",
        type=_json_object,
        default=None,
        help='JSON: parameters per motion, e.g. \'{"sines": {"amplitude": 0.3}}\'',
    )
    _add_name_list(est, "--distractors", DISTRACTORS, "distractor", "walk,chair")
    est.add_argument(
        "--flows",
        type=name_list(names["flows"], "flow"),
        default="dis_medium,gt",
        help=f"comma-separated: {', '.join(names['flows'])} (default: dis_medium,gt)",
    )
    est.add_argument(
        "--configs",
        type=name_list(names["configs"], "configuration"),
        default="dije,fixed_point,paper",
        help=f"comma-separated configurations: {', '.join(names['configs'])} "
        "(default: dije,fixed_point,paper)",
    )
    est.add_argument(
        "--dis-settings",
        type=_json_object,
        default=None,
        help="JSON: DIS parameters of the DIS flows, e.g. '{\"PatchStride\": 6}' (dije_gym.flow)",
    )
    est.add_argument("--workers", type=_positive_int, default=2)
    est.add_argument("--out", type=_out_dir, default="outputs/bench_estimator")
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
    est.add_argument("--gate-alpha", type=_fraction, default=None, help="MotionGate alpha, in (0, 1]")
    est.add_argument("--no-transport-p", action="store_true", help="leave p in place (transport_p=False)")
    est.add_argument(
        "--no-figure",
        action="store_true",
        help="skip the process figure episode (the paper's figure: the first motion with its "
        "--motion-kwargs, the seated person, DIS medium, the defaults)",
    )
    _add_ray(est)
    _add_doc(est)
    est.set_defaults(handler=_bench_estimator)

    vac = sub.add_parser(
        "vacuum-resistance", help="the vacuum cleaner's resistance forwards vs sideways (N s/m)"
    )
    vac.add_argument("--force", type=_positive_float, default=2.0, help="push, N")
    _add_doc(vac)
    vac.set_defaults(handler=_bench_vacuum)

    servo = sub.add_parser("servo", help="servo controllers x distractors x tasks: success, tracking")
    servo.add_argument(
        "--tasks",
        type=name_list(names["tasks"], "task"),
        default="reach,rake,vacuum",
        help=f"comma-separated: {', '.join(names['tasks'])} (default: reach,rake,vacuum)",
    )
    servo.add_argument(
        "--controllers",
        type=name_list(names["controllers"], "controller"),
        default="dije,oracle,broyden,sparse_kf,random",
        help=f"comma-separated: {', '.join(names['controllers'])} (default: all)",
    )
    _add_name_list(servo, "--distractors", DISTRACTORS, "distractor", "none,walk,chair")
    servo.add_argument("--seeds", type=_positive_int, default=10)
    servo.add_argument(
        "--first-seed", type=_non_negative_int, default=0, help="seeds run from here (default: 0)"
    )
    servo.add_argument(
        "--tools",
        choices=("shipped", "family"),
        default="shipped",
        help="shipped: each task's own tool; family: reach with --n-tools generated tools (default: shipped)",
    )
    servo.add_argument("--n-tools", type=_positive_int, default=20, help="tools of the family (default: 20)")
    servo.add_argument(
        "--family-seed",
        type=_non_negative_int,
        default=0,
        help="the family's tools are generate_tool(seed) from here (default: 0)",
    )
    servo.add_argument(
        "--flow", choices=names["flows"], default="dis", help="flow of DIJEWrapper (default: dis)"
    )
    servo.add_argument("--frames", type=_positive_int, default=600)
    servo.add_argument("--workers", type=_positive_int, default=2)
    servo.add_argument("--out", type=_out_dir, default="outputs/bench_servo")
    servo.add_argument("--no-video", action="store_true", help="skip the recorded DIJE episode")
    servo.add_argument(
        "--servo-kwargs", type=_json_object, default=None, help="JSON for the servos, e.g. '{\"period\": 7}'"
    )
    servo.add_argument(
        "--wrapper-kwargs",
        type=_json_object,
        default=None,
        help="JSON for DIJEWrapper, e.g. '{\"scale\": 2}' (its flow is --flow)",
    )
    _add_ray(servo)
    _add_doc(servo)
    servo.set_defaults(handler=_bench_servo)

    rl = sub.add_parser("rl", help="SB3 agents (trained where missing) beside the scripted servos")
    rl.add_argument(
        "--runs",
        type=_run_list,
        default=None,
        help="comma-separated task/algo/obs/steps[/seeds] (default: DEFAULT_RUNS, docs/rl.md)",
    )
    rl.add_argument("--seeds", type=_positive_int, default=1)
    rl.add_argument(
        "--out", type=_out_dir, default="runs", help="run folders; summary.md and learning_curves_<task>.png"
    )
    rl.add_argument("--workers", type=_positive_int, default=2)
    rl.add_argument("--episodes", type=_positive_int, default=10, help="evaluation episodes per model")
    rl.add_argument("--frames", type=_positive_int, default=200, help="frames per evaluation episode")
    rl.add_argument("--distractor", choices=DISTRACTORS, default="walk")
    _add_ray(rl)
    _add_doc(rl)
    rl.set_defaults(handler=_bench_rl)


def build_parser() -> argparse.ArgumentParser:
    """The ``dije-gym`` parser: every subcommand with its options and its handler."""
    from dije_gym.baselines.bench.estimator import CONFIGS
    from dije_gym.baselines.controllers import CONTROLLERS
    from dije_gym.baselines.controllers.motions import MOTIONS
    from dije_gym.baselines.rl import ALGOS, OBS_SETS
    from dije_gym.flow import FLOW_BACKENDS
    from dije_gym.tasks import TASKS

    names = {
        "tasks": tuple(TASKS),
        "controllers": tuple(CONTROLLERS),
        "motions": tuple(MOTIONS),
        "configs": tuple(CONFIGS),
        "flows": (*FLOW_BACKENDS, "gt"),
    }
    parser = _Parser(
        prog=PROG,
        description="DIJE on a simulated humanoid: the demo, the benchmarks, SB3 training and evaluation.",
        epilog=f"A mistake in the arguments prints one line and exits 2; {TRACEBACK_VARIABLE}=1 shows "
        "the traceback of one that turns out to be a bug.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser("demo", help="render Reach with a distractor and its ground truth to MP4 + PNG")
    demo.add_argument("--out", type=_out_dir, default="outputs", help="output folder (default: outputs)")
    demo.add_argument("--distractor", choices=DISTRACTORS, default="walk", help="(default: walk)")
    demo.add_argument(
        "--seconds", type=_positive_float, default=10.0, help="length of the video (default: 10)"
    )
    demo.add_argument("--seed", type=_non_negative_int, default=None, help="(default: the demo's own)")
    demo.add_argument("--width", type=_positive_int, default=320)
    demo.add_argument("--height", type=_positive_int, default=240)
    demo.set_defaults(handler=_demo)

    bench = sub.add_parser("bench", help="benchmarks; print Markdown tables (--doc writes them into docs/)")
    _add_bench_parsers(bench.add_subparsers(dest="bench", required=True, metavar="BENCHMARK"), names)

    train = sub.add_parser("train", help="train an SB3 agent (PPO, SAC, TD3) on a task and observation set")
    train.add_argument("--task", choices=names["tasks"], default="reach", help="(default: reach)")
    train.add_argument("--algo", choices=ALGOS, default="sac", help="(default: sac)")
    train.add_argument("--obs", choices=OBS_SETS, default="dije", help="observation set (default: dije)")
    train.add_argument("--steps", type=_positive_int, default=50_000)
    train.add_argument("--seed", type=_non_negative_int, default=0)
    train.add_argument(
        "--n-envs", type=_positive_int, default=1, help="parallel envs (SubprocVecEnv when > 1)"
    )
    train.add_argument("--distractor", choices=DISTRACTORS, default="walk")
    train.add_argument(
        "--out",
        type=_out_dir,
        default="runs",
        help="parent of the run's folder OUT/<task>_<algo>_<obs_set>_s<seed>, which holds the model "
        "(model.zip), checkpoints, TensorBoard logs and the learning curve's evaluations",
    )
    train.add_argument(
        "--hyperparams", type=_json_object, default=None, help="JSON overrides of the defaults"
    )
    train.add_argument("--episode-frames", type=_positive_int, default=200, help="training episode length")
    train.add_argument(
        "--task-kwargs", type=_json_object, default=None, help="JSON for gym.make, e.g. '{\"success_px\": 8}'"
    )
    train.add_argument("--eval-every", type=_positive_int, default=2000, help="env steps between evaluations")
    train.add_argument("--eval-episodes", type=_positive_int, default=5, help="episodes an evaluation")
    train.set_defaults(handler=_train)

    evaluate = sub.add_parser(
        "eval", help="evaluate a saved agent (or a scripted servo): a row in the servo benchmark's columns"
    )
    evaluate.add_argument("model", nargs="?", help="model.zip written by dije-gym train")
    evaluate.add_argument(
        "--scripted", choices=names["controllers"], help="instead of a model: a scripted controller"
    )
    evaluate.add_argument(
        "--task",
        choices=names["tasks"],
        default="reach",
        help="the scripted controller's task (default: reach)",
    )
    evaluate.add_argument("--episodes", type=_positive_int, default=10)
    evaluate.add_argument("--distractor", choices=DISTRACTORS, default="walk")
    evaluate.add_argument("--frames", type=_positive_int, default=200)
    evaluate.set_defaults(handler=_eval)

    curves = sub.add_parser(
        "curves", help="learning curves (success rate vs env steps) of training runs as PNG"
    )
    curves.add_argument("runs", nargs="+", metavar="RUN", help="run folders written by dije-gym train")
    curves.add_argument("--out", type=_out_file, default="outputs/learning_curves.png")
    curves.add_argument(
        "--reference",
        type=_reference,
        action="append",
        default=[],
        help="NAME=RATE, a dashed line (e.g. 'DIJE servo=0.9'); repeatable",
    )
    curves.set_defaults(handler=_curves)
    return parser


# --- main ----------------------------------------------------------------------------------------


def _command(args: argparse.Namespace) -> str:
    return " ".join(name for name in (args.command, getattr(args, "bench", None)) if name)


def _needs_rl_extra(err: ImportError) -> bool:
    if err.name:
        return err.name.partition(".")[0] in RL_MODULES
    # SB3 raises a nameless ImportError when tensorboard is missing and a log folder is set
    return "tensorboard" in str(err)


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run ``dije-gym`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status:
    0 done, 2 a user error (one line on stderr)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help: argparse printed it and exits; a status to return here
        return done.code if isinstance(done.code, int) else 0
    except UserError as err:
        return _fail(err.prog, str(err))
    args.argv = argv  # the reports' stamp quotes the command
    try:
        return args.handler(args)
    except UserError as err:
        return _fail(err.prog, str(err))
    except ImportError as err:
        if not _needs_rl_extra(err):
            raise
        return _fail(PROG, f"{_command(args)} needs the RL extra: {RL_EXTRA}")
    except FileNotFoundError as err:
        if os.environ.get(TRACEBACK_VARIABLE):
            raise
        return _fail(PROG, f"no such file or folder: {err.filename}" if err.filename else str(err))
    except ValueError as err:
        if os.environ.get(TRACEBACK_VARIABLE):
            raise
        return _fail(PROG, str(err))


if __name__ == "__main__":
    sys.exit(main())
