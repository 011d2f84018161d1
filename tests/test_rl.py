"""SB3 on the DIJE tasks: observation sets, the float-map extractor, tiny training runs."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from dije_gym.baselines.rl.observations import OBS_SETS, make_rl_env, map_extractor_class
from dije_gym.baselines.rl.train import (
    ALGOS,
    eval_curve,
    evaluate,
    evaluate_scripted,
    hyperparams,
    learning_curve,
    train,
)

TINY = {
    "ppo": {"n_steps": 32, "batch_size": 16, "n_epochs": 1},
    "sac": {"learning_starts": 32, "batch_size": 16, "buffer_size": 200},
    "td3": {"learning_starts": 32, "batch_size": 16, "buffer_size": 200},
}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("obs_set", OBS_SETS)
def test_observation_sets_fit_their_spaces(obs_set):
    env = make_rl_env("reach", obs_set, max_episode_steps=20)
    obs, info = env.reset(seed=0)
    for _ in range(3):
        assert env.observation_space.contains(obs)
        obs, _, _, _, info = env.step(env.action_space.sample())
    vector = obs["vector"] if obs_set == "dije_maps" else obs
    # the first two entries are p_self in [-1, 1] image coordinates: true or tracked
    expected = 2 * info["p_self"] / np.array([319, 239]) - 1
    tolerance = 1e-5 if obs_set == "privileged" else 0.02  # the tracked point, within ~3 px
    np.testing.assert_allclose(vector[:2], expected, atol=tolerance)
    env.close()


@pytest.mark.parametrize("obs_set", ["privileged", "dije"])
def test_rl_envs_pass_check_env_and_rebuild_from_their_spec(obs_set):
    """Every wrapper records its arguments in env.spec: gym.make(env.spec) is the same stack,
    stepping alike."""
    env = make_rl_env("reach", obs_set, max_episode_steps=20)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the vector's unbounded Box is legitimate
        check_env(env, skip_render_check=True)
    twin = gym.make(env.spec)
    a, _ = env.reset(seed=3)
    b, _ = twin.reset(seed=3)
    for _ in range(5):
        action = env.action_space.sample()
        a, b = env.step(action)[0], twin.step(action)[0]
    np.testing.assert_array_equal(a, b)
    env.close()
    twin.close()


def _dije_wrapper(env):
    import dije_gym

    while not isinstance(env, dije_gym.DIJEWrapper):
        env = env.env
    return env


def test_the_rl_pipeline_is_the_lean_flow_unguided_and_evaluation_rebuilds_the_recorded_one(
    tmp_path, monkeypatch
):
    import json

    import dije_gym.baselines.rl.train as train_module

    env = make_rl_env("reach", "dije", max_episode_steps=5)
    wrapper = _dije_wrapper(env)
    assert (wrapper.flow_name, wrapper.scale, wrapper._flow.guided) == ("dis_changed", 2, False)
    assert not wrapper._flow.source_test and wrapper._flow.unsourced is None
    env.close()
    env = make_rl_env("reach", "dije_maps", max_episode_steps=5)  # it observes the label
    assert _dije_wrapper(env)._flow.source_test and not _dije_wrapper(env)._flow.guided
    env.close()
    # A run recorded before RL_FLOW_KWARGS saw the wrapper's default flow: the guided one.
    built = []
    real = train_module.make_rl_env

    def spy(*args, **kwargs):
        env = real(*args, **kwargs)
        flow = _dije_wrapper(env)._flow
        built.append((flow.guided, flow.source_test))
        return env

    path = train(
        "reach", "ppo", "dije", steps=32, out_dir=tmp_path, overrides=TINY["ppo"], max_episode_steps=16
    )
    config_path = path.parent / "config.json"
    config = json.loads(config_path.read_text())
    assert config["dije"] == {
        "flow": "dis_changed",
        "scale": 2,
        "flow_kwargs": {"guided": False, "source_test": False},
    }
    monkeypatch.setattr(train_module, "make_rl_env", spy)
    evaluate(path, episodes=1, frames=3)
    del config["dije"]["flow_kwargs"]
    config_path.write_text(json.dumps(config))
    evaluate(path, episodes=1, frames=3)
    assert built == [(False, False), (True, False)]


def test_the_arm_state_is_its_velocity_and_servo_lead():
    env = make_rl_env("reach", "privileged", distractor="none", max_episode_steps=20)
    obs, _ = env.reset(seed=1)
    base = env.unwrapped
    nj, max_dq = len(base.active_joints), base.max_dq
    start_target = base.servo_targets()
    q_before = obs[6 : 6 + nj]
    action = np.array([1.0, -0.5, 0.25, 0.0], np.float32)
    obs, *_ = env.step(action)
    q, delta, lead = obs[6 : 6 + nj], obs[6 + nj : 6 + 2 * nj], obs[6 + 2 * nj :]
    np.testing.assert_allclose(delta, (q - q_before) / max_dq, atol=1e-4)
    np.testing.assert_allclose(lead, (start_target + action * max_dq - q) / max_dq, atol=1e-4)
    assert lead[0] > 0.1 and lead[1] < -0.05  # the servo lags the commanded increments
    env.close()


def test_the_map_extractor_takes_signed_float_maps():
    env = make_rl_env("reach", "dije_maps", max_episode_steps=5)
    space = env.observation_space
    extractor = map_extractor_class()(space, features_dim=64)
    batch = {
        "vector": torch.zeros((2, *space["vector"].shape)),
        "maps": torch.tensor(np.stack([space["maps"].low, space["maps"].high])),  # -5 and +5
    }
    out = extractor(batch)
    assert out.shape == (2, 64) and torch.isfinite(out).all()
    assert not torch.equal(out[0], out[1])  # the sign of J reaches the features
    env.close()


@pytest.mark.parametrize("obs_set", OBS_SETS)
@pytest.mark.parametrize("algo", ALGOS)
def test_each_algorithm_trains_saves_reloads_and_evaluates(tmp_path, algo, obs_set):
    path = train(
        "reach",
        algo,
        obs_set,
        steps=64,
        out_dir=tmp_path,
        checkpoint_every=32,
        overrides=TINY[algo],
        max_episode_steps=16,
        eval_every=32,
        eval_episodes=2,
    )
    assert path.is_file() and (path.parent / "tb").is_dir()
    steps, success = eval_curve(path.parent)
    assert steps.tolist() == [32, 64] and np.all((0 <= success) & (success <= 1))
    assert sorted(p.name for p in (path.parent / "checkpoints").iterdir()) == [
        f"{algo}_32_steps.zip",
        f"{algo}_64_steps.zip",
    ]
    result = evaluate(path, episodes=1, frames=10)
    assert result["algo"] == algo and result["obs_set"] == obs_set and 0 <= result["success_rate"] <= 1
    assert result["steps"] == 64 and result["timesteps"] >= 64  # the budget, and what ran


def test_subproc_vec_env_trains_with_the_wrapped_env(tmp_path):
    path = train(
        "reach",
        "ppo",
        "dije",
        steps=64,
        out_dir=tmp_path,
        n_envs=2,
        overrides=TINY["ppo"],
        max_episode_steps=16,
    )
    assert path.is_file()
    steps, success = learning_curve(path.parent)
    # 2 envs x 32 steps in 16-frame episodes: 4 episodes, steps counted across both envs
    assert len(steps) == 4 and steps[-1] == 64 and np.all((0 <= success) & (success <= 1))


def test_the_scripted_oracle_reaches_its_target_under_the_evaluation_protocol():
    result = evaluate_scripted("oracle", "reach", episodes=1, distractor="none", frames=150)
    assert result["success_rate"] == 1.0 and result["median_final_px"] < 6
    assert result["obs_set"] == "scripted" and result["steps"] == 0


@pytest.mark.parametrize(
    "algo, obs_set, match", [("a2c", "dije", "unknown algo 'a2c'"), ("sac", "rgb", "unknown obs")]
)
def test_bad_choices_raise(algo, obs_set, match):
    with pytest.raises(ValueError, match=match):
        hyperparams(algo, obs_set)


def test_bench_rl_trains_what_is_missing_and_tabulates_beside_the_scripted_servos(tmp_path):
    from dije_gym.baselines.bench.rl import bench_rl, format_table, plot_task

    kwargs = {"seeds": 1, "out_dir": tmp_path, "workers": 1, "episodes": 1, "frames": 10}
    results = bench_rl(("reach/td3/privileged/64",), **kwargs)
    assert sorted((r["algo"], r["obs_set"]) for r in results) == [
        ("dije", "scripted"),
        ("oracle", "scripted"),
        ("td3", "privileged"),
    ]
    model = tmp_path / "reach_td3_privileged_s0" / "model.zip"
    trained_at = model.stat().st_mtime_ns
    table = format_table(results, "reach")
    assert (
        "| TD3 | privileged | 64 | 1 |" in table and "| scripted oracle servo | scripted | 0 | - |" in table
    )
    assert "not reached" in table  # no evaluation during a 64-step run
    plot_task(results, "reach", tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 1000
    bench_rl(("reach/td3/privileged/64",), **kwargs)  # the same budget again: nothing retrains
    assert model.stat().st_mtime_ns == trained_at


@pytest.mark.parametrize(
    "run, match",
    [
        ("reach/sac/dije", "task/algo/obs/steps"),
        ("reach/sac/dije/10/2/1", "task/algo/obs/steps"),
        ("reach/sac/dije/0", "task/algo/obs/steps"),
        ("reacher/sac/dije/10", "unknown task 'reacher'"),
        ("reach/a2c/dije/10", "unknown algo 'a2c'"),
        ("reach/sac/pixels/10", "unknown obs set 'pixels'"),
    ],
)
def test_bad_run_specs_raise(run, match):
    from dije_gym.baselines.bench.rl import RunSpec

    with pytest.raises(ValueError, match=match):
        RunSpec.parse(run)
