"""``runner.run_episode``: the metrics every benchmark reads, against the info stream."""

import gymnasium as gym
import numpy as np

import dije_gym  # noqa: F401  (registers the envs)
from dije_gym.baselines.controllers import OracleServo
from dije_gym.baselines.runner import run_episode, success_summary


def test_metrics_match_the_frames_they_summarise():
    env = gym.make("DIJE/Reach-v0", retarget_every=40, max_episode_steps=None)
    seen = []
    result = run_episode(
        env, OracleServo(env), seed=3, frames=100, on_frame=lambda k, o, i: seen.append((k, i))
    )
    assert [k for k, _ in seen] == list(range(1, 101))
    successes = [k for k, info in seen if info["success"]]
    assert successes, "the oracle reaches its first target in 100 frames"
    assert result["first_success"] == successes[0]
    # Segments end on the frame before each retarget (40, 80) and at the last frame (100).
    assert [s["final_px"] for s in result["segments"]] == [
        seen[k - 1][1]["distance_px"] for k in (39, 79, 100)
    ]
    reached = [
        any(info["success"] for k, info in seen if lo < k <= hi) for lo, hi in ((0, 39), (39, 79), (79, 100))
    ]
    assert [s["reached"] for s in result["segments"]] == reached
    assert [s["start_px"] for s in result["segments"][1:]] == [
        seen[k - 1][1]["distance_px"] for k in (40, 80)
    ]
    assert result["final_px"] == seen[-1][1]["distance_px"]
    assert np.isnan(result["track_error_px"])
    # Ending on a retarget (frame 80): the final error is the last pursued target's, frame 79's.
    again = run_episode(env, OracleServo(env), seed=3, frames=80)
    assert (
        again["final_px"] == seen[78][1]["distance_px"] == again["segments"][-1]["final_px"]
    )  # no tracker without DIJEWrapper
    env.close()


def test_truncation_ends_the_episode():
    env = gym.make("DIJE/Reach-v0", max_episode_steps=12)
    result = run_episode(env, OracleServo(env), seed=0, frames=50)
    assert result["frames"] == 12 and len(result["segments"]) == 1
    env.close()


def test_success_summary():
    rows = [{"first_success": 10, "final_px": 1.0}, {"first_success": None, "final_px": 9.0},
            {"first_success": 30, "final_px": 2.0}]  # fmt: skip
    summary = success_summary(rows)
    assert summary == {
        "episodes": 3,
        "success_rate": 2 / 3,
        "median_first_success": 20.0,
        "median_final_px": 2.0,
    }


def test_a_point_held_still_far_from_its_target_is_no_runaway_but_one_lost_is():
    class Hold:
        def act(self, obs):
            return np.zeros(4, np.float32)

    class Away:
        def act(self, obs):
            return np.array([-1.0, -1.0, 0.0, 0.0], np.float32)  # lower and swing the arm out

    env = gym.make("DIJE/Reach-v0", max_episode_steps=None)
    assert not run_episode(env, Hold(), seed=1, frames=20)["runaway"]
    lost = run_episode(env, Away(), seed=1, frames=150)
    assert lost["runaway"] and (not lost["final_in_view"] or lost["final_px"] > 2 * lost["start_px"])
    env.close()
