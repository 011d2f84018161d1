"""``dije-gym train`` / ``dije-gym eval``: SB3 agents (PPO, SAC, TD3) on the DIJE tasks.

Read top to bottom: the hyperparameters per algorithm (RL-Zoo style, one dict per algorithm,
overrides per observation set), the environment (``rl.make_rl_env``, vectorised with
``SubprocVecEnv`` when ``n_envs`` > 1: the wrapped envs pickle), the model, the callbacks
(progress bar, checkpoints), ``learn`` with TensorBoard logs, the saved model; then the
evaluation that reports the servo benchmark's columns.

The defaults are SB3's and RL Zoo's usual ones for small continuous-control tasks, with
short episodes (200 frames), a 100,000-entry replay buffer and Gaussian action noise 0.1 for
TD3 (SB3's TD3 has none by default: it would not explore). Two choices
around them were measured on Reach (docs/rl.md): the observation's
arm state (``rl.RLObservation``) and the distance-reward weight (``observations.TASK_KWARGS``).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from dije_gym.baselines.rl.observations import (
    OBS_SETS,
    RL_FLOW,
    RL_SCALE,
    make_rl_env,
    map_extractor_class,
    rl_flow_kwargs,
)

ALGOS = ("ppo", "sac", "td3")
HYPERPARAMS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 512, "batch_size": 64, "gae_lambda": 0.95, "gamma": 0.98, "learning_rate": 3e-4},
    "sac": {"buffer_size": 100_000, "learning_starts": 1000, "batch_size": 256, "gamma": 0.98},
    "td3": {
        "buffer_size": 100_000,
        "learning_starts": 1000,
        "batch_size": 256,
        "gamma": 0.98,
        "noise_std": 0.1,
    },
}
# Batches of 256 through the map CNNs (actor, critics, targets) take a SAC gradient step 45 ms
# on a CPU core against 20 ms at 64, longer than an env step; 64 keeps a run within hours. (The
# 100,000-entry buffer holds ~2 KB transitions: 0.2 GB, ``rl.transition_bytes``.)
MAP_OVERRIDES: dict[str, dict[str, Any]] = {"sac": {"batch_size": 64}, "td3": {"batch_size": 64}}


EVAL_SEED = 10_000  # evaluation episodes use seeds from here: the training never drew them


def hyperparams(algo: str, obs_set: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The keyword arguments of the SB3 model for ``algo`` on ``obs_set``."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid: {', '.join(ALGOS)}")
    if obs_set not in OBS_SETS:
        raise ValueError(f"unknown obs set {obs_set!r}; valid: {', '.join(OBS_SETS)}")
    params = dict(HYPERPARAMS[algo])
    if obs_set == "dije_maps":
        params.update(MAP_OVERRIDES.get(algo, {}))
        params["policy_kwargs"] = {"features_extractor_class": map_extractor_class()}
    params.update(overrides or {})
    return params


def _model_class(algo: str):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def _progress_callback(total: int):
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="train", unit="step")

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return Progress()


def train(
    task: str = "reach",
    algo: str = "sac",
    obs_set: str = "dije",
    steps: int = 50_000,
    seed: int = 0,
    out_dir: str | Path = "runs",
    n_envs: int = 1,
    distractor: str = "walk",
    checkpoint_every: int = 10_000,
    overrides: dict[str, Any] | None = None,
    max_episode_steps: int = 200,
    eval_every: int = 2000,
    eval_episodes: int = 5,
    task_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
) -> Path:
    """Train one agent (with a progress bar unless ``progress`` is False); returns the saved
    model's path (``<out>/<task>_<algo>_<obs>_s<seed>``).

    Every ``eval_every`` env steps the deterministic policy runs ``eval_episodes`` episodes
    on a separate env (seeds from ``seed + EVAL_SEED``): the learning curve
    (``<run>/eval/evaluations.npz``, SB3's ``EvalCallback`` format). ``task_kwargs`` go to
    ``gym.make`` over ``observations.TASK_KWARGS``.
    """
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    params = hyperparams(algo, obs_set, overrides)
    noise_std = params.pop("noise_std", None)  # RL Zoo's key: JSON cannot hold the noise object
    run = Path(out_dir) / f"{task}_{algo}_{obs_set}_s{seed}"
    run.mkdir(parents=True, exist_ok=True)
    env_kwargs = {
        "task": task,
        "obs_set": obs_set,
        "distractor": distractor,
        "max_episode_steps": max_episode_steps,
        "task_kwargs": task_kwargs,
    }
    env = make_vec_env(
        make_rl_env,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv,
        monitor_dir=str(run / "monitor"),
        monitor_kwargs={"info_keywords": ("is_success",)},
    )
    eval_env = make_vec_env(make_rl_env, n_envs=1, seed=seed + EVAL_SEED, env_kwargs=env_kwargs)
    if noise_std is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        nj = env.action_space.shape[0]
        params["action_noise"] = NormalActionNoise(np.zeros(nj), np.full(nj, float(noise_std)))
    policy = "MultiInputPolicy" if obs_set == "dije_maps" else "MlpPolicy"
    model = _model_class(algo)(policy, env, seed=seed, tensorboard_log=str(run / "tb"), verbose=0, **params)
    callbacks = [
        *([_progress_callback(steps)] if progress else []),
        CheckpointCallback(max(checkpoint_every // n_envs, 1), str(run / "checkpoints"), name_prefix=algo),
        EvalCallback(
            eval_env,
            n_eval_episodes=eval_episodes,
            eval_freq=max(eval_every // n_envs, 1),
            log_path=str(run / "eval"),
            deterministic=True,
            verbose=0,
        ),
    ]
    with warnings.catch_warnings():  # the evaluation env is deliberately a single DummyVecEnv
        warnings.filterwarnings("ignore", "Training and eval env are not of the same type")
        model.learn(total_timesteps=steps, callback=callbacks, tb_log_name=algo)
    path = run / "model.zip"
    model.save(path)
    config = {"task": task, "algo": algo, "obs_set": obs_set, "steps": steps, "seed": seed}
    extra = {"distractor": distractor, "n_envs": n_envs, "episode_frames": max_episode_steps}
    # what it ran: PPO rounds the budget up to whole rollouts (steps stays the budget asked for)
    extra["timesteps"] = int(model.num_timesteps)
    extra["task_kwargs"] = task_kwargs or {}
    # the pipeline its observations came from
    extra["dije"] = {"flow": RL_FLOW, "scale": RL_SCALE, "flow_kwargs": rl_flow_kwargs(obs_set)}
    (run / "config.json").write_text(json.dumps({**config, **extra, "hyperparams": overrides or {}}))
    env.close()
    eval_env.close()
    return path


def _run_episodes(env, policy, episodes: int, frames: int) -> dict:
    """The evaluation protocol: ``episodes`` episodes of ``frames`` frames on seeds from
    ``EVAL_SEED`` (``runner.run_episode``); the servo benchmark's columns (first target
    reached, median frames to first success, median final error)."""
    from dije_gym.baselines.runner import run_episode, success_summary

    try:
        results = [run_episode(env, policy, EVAL_SEED + episode, frames) for episode in range(episodes)]
    finally:
        env.close()
    return success_summary(results)


def evaluate(model_path: str | Path, episodes: int = 10, distractor: str = "walk", frames: int = 200) -> dict:
    """Run a saved agent deterministically under the evaluation protocol (``_run_episodes``)
    on its task; returns its config and the servo benchmark's columns."""
    model_path = Path(model_path)
    config = json.loads((model_path.parent / "config.json").read_text())
    model = _model_class(config["algo"]).load(model_path, device="cpu")
    task_kwargs = config.get("task_kwargs")  # absent in runs from before task_kwargs existed
    # Runs from before the RL envs' lean pipeline saw DIS medium on the camera's pixels; runs
    # from before RL_FLOW_KWARGS the wrapper's default flow arguments (the guided flow), and on
    # a coarser grid no source test (it ran at the camera's pixels only until then).
    dije = config.get("dije", {"flow": "dis", "scale": 1})
    flow_kwargs = dije.get("flow_kwargs", {})
    if dije["scale"] != 1:
        flow_kwargs = {"source_test": False, **flow_kwargs}
    env = make_rl_env(
        config["task"],
        config["obs_set"],
        distractor,
        max_episode_steps=frames,
        task_kwargs=task_kwargs,
        flow=dije["flow"],
        scale=dije["scale"],
        flow_kwargs=flow_kwargs,
    )
    from dije_gym.baselines.runner import ModelPolicy

    result = _run_episodes(env, ModelPolicy(model), episodes, frames)
    return {**config, "distractor": distractor, **result}


def evaluate_scripted(
    controller: str, task: str = "reach", episodes: int = 10, distractor: str = "walk", frames: int = 200
) -> dict:
    """A scripted controller of ``bench servo`` (``dije``, ``oracle``, ...) under the same
    protocol as ``evaluate``, on the wrapped task with DIS flow, from J = 0 each episode: its
    row beside the agents'."""
    import gymnasium as gym

    import dije_gym
    from dije_gym.baselines.controllers import make_controller
    from dije_gym.tasks import task_id

    env = dije_gym.DIJEWrapper(gym.make(task_id(task), distractor=distractor, max_episode_steps=frames))
    policy = make_controller(controller, env, seed=0)
    result = _run_episodes(env, policy, episodes, frames)
    return {"task": task, "algo": controller, "obs_set": "scripted", "steps": 0, "seed": 0, **result}


def eval_curve(run: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(env steps, success rate of the deterministic policy's evaluation episodes) from a run's
    ``eval/evaluations.npz``: success is ``is_success`` at an episode's last frame."""
    log = Path(run) / "eval" / "evaluations.npz"
    if not log.is_file():
        return np.zeros(0), np.zeros(0)
    data = np.load(log)
    return data["timesteps"].astype(float), data["successes"].mean(axis=1)


def learning_curve(run: str | Path, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(env steps, success rate over the last ``window`` training episodes, exploration
    noise and all) from a run's Monitor logs (all its parallel envs, in the order the
    episodes ended)."""
    import csv

    rows = []
    for log in sorted((Path(run) / "monitor").glob("*.monitor.csv")):
        with open(log, newline="") as f:
            next(f)  # Monitor's JSON header line
            rows += [(float(r["t"]), int(r["l"]), r["is_success"] == "True") for r in csv.DictReader(f)]
    if not rows:
        return np.zeros(0), np.zeros(0)
    rows.sort()
    steps = np.cumsum([length for _, length, _ in rows])
    done = np.array([ok for _, _, ok in rows], float)
    success = np.array([done[max(0, i + 1 - window) : i + 1].mean() for i in range(len(done))])
    return steps, success


def draw_references(ax, references: dict[str, float]) -> None:
    """Dashed lines at the success rates of reference controllers (name -> rate)."""
    for i, (name, rate) in enumerate(references.items()):
        ax.axhline(rate, ls="--", lw=1, color="k", alpha=0.5)
        ax.text(0, rate, f" {name}", va="top" if i % 2 else "bottom", fontsize=7)  # equal rates stay legible


def plot_learning_curves(
    runs: list[str | Path], path: str | Path, references: dict[str, float] | None = None
):
    """Success rate against env steps, one colour per run: the deterministic evaluations
    (solid, markers) and the training episodes (thin); ``references`` (name -> success rate,
    e.g. the scripted DIJE servo's and the oracle's from ``bench servo``) as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for run in runs:
        steps, success = eval_curve(run)
        line = ax.plot(steps, success, "o-", ms=3, label=f"{Path(run).name} (evaluation)")[0]
        steps, success = learning_curve(run)
        ax.plot(steps, success, lw=0.8, alpha=0.5, color=line.get_color())
    draw_references(ax, references or {})
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate (thin: last 20 training episodes)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
