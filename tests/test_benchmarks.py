"""The benchmark commands run end to end on tiny budgets (their numbers go in docs/)."""

import json

import numpy as np
import pytest

from dije_gym.baselines.bench.estimator import estimator_episode, format_summary, summarize
from dije_gym.baselines.bench.estimator_speed import _setup, _time_setups


def test_estimator_episode_measures_against_ground_truth(tmp_path):
    result = estimator_episode(
        0,
        "walk",
        "sines",
        seconds=2.0,
        still_seconds=0.5,
        flows=("gt",),
        configs=("paper", "dije"),
        every=10,
        record=tmp_path / "figure",
    )
    series = result["series"]["gt/paper"]
    # every 10th frame, then every frame from the last second of motion on
    assert series["frame"] == [10, 20, 30, *range(31, 76)]
    assert all(0 <= v <= 1 for v in series["iou"] + series["leak"])
    # with exact flow, one second of motion already beats the zero initial J (error 1.0)
    assert result["series"]["gt/dije"]["j_error"][-1] < 0.9
    assert (tmp_path / "figure.png").is_file() and (tmp_path / "figure.mp4").stat().st_size > 1000
    rows = summarize([result], measure_from=0.0)
    assert [r["config"] for r in rows] == ["gt/paper", "gt/dije"]
    table = format_summary(rows)
    assert "| sines | walk | gt/paper | 1 |" in table
    json.dumps(result)  # what bench_estimator writes


def test_the_benchs_dije_configuration_is_the_wrappers_defaults():
    """The estimator table's ``dije`` rows must measure what ``DIJEWrapper`` runs by default
    (its flow with the still, guided and refute tests): the same episode, the same J."""
    import gymnasium as gym

    import dije_gym
    from dije_gym.baselines.bench.estimator import SERVO_RETARGET
    from dije_gym.baselines.controllers.motions import make_motion
    from dije_gym.baselines.metrics import j_error, moving_mask

    result = estimator_episode(
        0, "walk", "babble", seconds=1.5, still_seconds=0.0, flows=("dis_medium",), configs=("dije",), every=5
    )
    series = result["series"]["dis_medium/dije"]
    env = dije_gym.DIJEWrapper(
        gym.make("DIJE/Reach-v0", distractor="walk", max_episode_steps=None, retarget_every=SERVO_RETARGET)
    )
    obs, _ = env.reset(seed=0)
    policy = make_motion("babble", env, 0)
    policy.reset()
    errors = {}
    for k in range(1, series["frame"][-1] + 1):
        obs, *_ = env.step(policy.act(obs))
        if k in series["frame"]:
            gt = env.unwrapped.ground_truth()
            errors[k] = j_error(env.estimator.J, gt.jacobian, moving_mask(gt))
    env.close()
    assert env._flow.refute_box and env._flow.guided and env._flow.still_test
    np.testing.assert_allclose([errors[k] for k in series["frame"]], series["j_error"], rtol=1e-6)


def test_the_summary_weighs_the_regular_samples_and_compares_the_stillness_by_the_second():
    """A hand-made episode: 60 frames of motion at 30 fps sampled every 10 frames, then every
    frame from frame 31; the IoU is 0.8 while moving, 0.5 for the first second still, 0.7 after."""
    frames = [10, 20, 30, *range(31, 121)]
    iou = [0.8 if f <= 60 else 0.5 if f <= 90 else 0.7 for f in frames]
    error = [1.0 if f % 10 == 0 else 100.0 for f in frames]  # the dense samples must not count
    series = {"frame": frames, "iou": iou, "j_error": error, "leak": [0.0] * len(frames)}
    result = {
        "motion": "babble",
        "distractor": "walk",
        "moving_frames": 60,
        "fps": 30,
        "every": 10,
        "series": {"gt/dije": series},
        "baseline": {"gt": {"frame": frames, "iou": iou}},
    }
    (row,) = summarize([result], measure_from=0.0)
    assert row["j_error"] == (1.0, 1.0)
    np.testing.assert_allclose(row["iou"], (0.8, 0.8))
    np.testing.assert_allclose(row["still_dip"], (0.3, 0.3))
    np.testing.assert_allclose(row["still_drop"], (0.1, 0.1))
    assert "| 0.30 (0.30) | 0.10 (0.10) |" in format_summary([row])
    # a result written before the stray-pixel metric existed: its column is empty
    assert np.isnan(row["stray"][0]) and "| 0.80 (0.80) | - | 0.00 (0.00) |" in format_summary([row])


def test_frames_with_the_arm_out_of_view_count_stray_pixels_not_a_zero_iou():
    """Two seeds: one with the arm in view at IoU 0.6 on every frame; one where the arm is out
    of view on the frames 20 and 30 with 4 and 8 pixels labelled, IoU 0.9 on the others."""
    from dije_gym.baselines.metrics import iou, stray_pixels

    reference = np.zeros((4, 5), bool)
    label = np.zeros((4, 5), bool)
    label[0, :3] = True
    assert np.isnan(iou(label, reference)) and stray_pixels(label, reference) == 3
    reference[0, 1:4] = True
    assert iou(label, reference) == 0.5 and np.isnan(stray_pixels(label, reference))

    frames = [10, 20, 30, 40]
    nan = float("nan")

    def run(iou_values, stray):
        n = len(frames)
        series = {"frame": frames, "iou": iou_values, "stray": stray, "j_error": [0.1] * n, "leak": [0.0] * n}
        return {
            "motion": "random",
            "distractor": "walk",
            "moving_frames": 40,
            "fps": 10,
            "every": 10,
            "series": {"gt/dije": series},
            "baseline": {"gt": {"frame": frames, "iou": [0.5] * n}},
        }

    (row,) = summarize(
        [run([0.6] * 4, [nan] * 4), run([0.9, nan, nan, 0.9], [nan, 4.0, 8.0, nan])], measure_from=0.0
    )
    np.testing.assert_allclose(row["iou"], (0.75, 0.6))
    assert row["stray"] == (6.0, 6.0)  # the one seed with such frames: 6 px on the mean
    assert "| 0.75 (0.60) | 6 (6) |" in format_summary([row])


def test_estimator_bench_rejects_unknown_names():
    # the command's half of this test is in test_cli.py
    with pytest.raises(ValueError, match="unknown configurations"):
        estimator_episode(0, "none", configs=("nosuch",))


def test_estimator_speed_rows():
    rng = np.random.default_rng(0)
    setups = [
        _setup(rng, 32, 24, 2, "predicted"),
        _setup(rng, 32, 24, 2, "fixed_point", "3 iterations", fixed_point_iterations=3),
    ]
    plain, variant = _time_setups(setups, repeats=3, reference_repeats=1, runs=2, desc="test")
    assert plain["fast_ms"] > 0 and plain["speedup"] > 1
    assert plain["transport"] == "predicted" and plain["size"] == "32x24" and plain["nj"] == 2
    assert variant["transport"] == "fixed_point, 3 iterations"


def test_scaling_bench_counts_envs_and_efficiency():
    from dije_gym.baselines.bench.scaling import env_counts, format_rows, vector_steps_per_second

    assert env_counts(1) == [1] and env_counts(2) == [1, 2] and env_counts(6) == [1, 2, 4, 6]
    assert vector_steps_per_second(2, "async", "bare", steps=3, width=32, height=24) > 0
    assert vector_steps_per_second(1, "sync", "rl", steps=3, width=64, height=48) > 0
    with pytest.raises(ValueError, match="unknown env kind 'wrapped'; valid: bare, wrapper, rl"):
        vector_steps_per_second(1, "sync", "wrapped", steps=3, width=32, height=24)
    row = {"env": "e", "mode": "sync", "envs": 2, "steps_per_s": 90.0, "per_env": 45.0, "efficiency": 0.9}
    assert "| e | sync | 2 | 90 | 45 | 0.90 |" in format_rows([row])


def test_flow_bench_measures_against_the_exact_flow():
    """A short run of ``bench flow``: every variant timed on the same frame pairs, its error
    against the exact flow small for the RL envs' flow and larger a pyramid level coarser."""
    from dije_gym.baselines.bench.flow import bench_flow, format_rows

    rows = bench_flow(seeds=1, frames=12, variants=("dis_lean", "dis_lean, a pyramid level coarser"))
    lean, coarse = rows
    assert lean["pairs"] == coarse["pairs"] == 2 * 7 and lean["ratio"] == 1.0
    assert 0 < lean["own_median"] <= lean["own_p90"] < 1.0
    assert coarse["own_mean"] > lean["own_mean"]
    assert "| dis_lean, a pyramid level coarser |" in format_rows(rows)


@pytest.mark.parametrize("scale", [1, 2])
def test_env_bench_times_every_stage_of_a_wrapped_step(scale):
    """``bench env``'s stage table on the pipeline it times (the refute test at scale 1 makes
    the wrapper read the flow backend's ``unrefuted`` through the timing shim)."""
    import gymnasium as gym

    import dije_gym
    from dije_gym.baselines.bench.env import _stage_breakdown, _Timed

    task = _Timed(gym.make("DIJE/Reach-v0", distractor="walk", width=160, height=120))
    env = dije_gym.DIJEWrapper(task, scale=scale)
    stages = _stage_breakdown(env, 6)
    env.close()
    assert "flow (DIS, still test)" in stages and "tracker" in stages
    timed = {k: v for k, v in stages.items() if not k.startswith("rest")}
    assert all(median > 0 and mean > 0 for median, mean in timed.values()), stages
