"""The servo controllers: the control law by hand, exploration, the sparse estimators, the
oracle on the real task, bad configuration."""

import gymnasium as gym
import numpy as np
import pytest

import dije_gym
from dije_gym.baselines import BroydenServo, DIJEServo, OracleServo, SparseKalmanServo
from dije_gym.baselines.bench.servo import run_servo_episode
from dije_gym.baselines.controllers import make_controller
from dije_gym.baselines.controllers.servo import (
    HOME_MAX,
    UNCONFIRMED_FRAMES,
    UNCONFIRMED_REJECTED,
    damped_pinv,
)
from dije_gym.tracking import HOME_STILL_FRAMES


@pytest.fixture
def wrapped():
    env = dije_gym.DIJEWrapper(
        gym.make("DIJE/Reach-v0", active_joints=["l_shoulder_p", "l_elbow_p", "l_wrist_p"])
    )
    yield env
    env.close()


def _obs(J, var, p, target):
    return {
        "J_self": np.asarray(J, np.float32),
        "J_self_var": np.asarray(var, np.float32),
        "p_self_est": np.asarray(p, np.float32),
        "self_point": np.zeros(2, np.float32),
        "target": np.asarray(target, np.float32),
        "joint_pos": np.zeros(3, np.float32),
        "joint_delta": np.zeros(3, np.float32),
        "joint_target": np.zeros(3, np.float32),
    }


def test_damped_pseudo_inverse_by_hand():
    J = np.array([[100.0, 0.0, 0.0], [0.0, 50.0, 0.0]])
    np.testing.assert_allclose(damped_pinv(J, 0.0), [[0.01, 0], [0, 0.02], [0, 0]])
    # lambda = 0.1 sigma_max = 10: diagonal entries s / (s^2 + 100)
    np.testing.assert_allclose(damped_pinv(J, 0.1), [[100 / 10100, 0], [0, 50 / 2600], [0, 0]])
    np.testing.assert_array_equal(damped_pinv(np.zeros((2, 3)), 0.1), 0)


def test_control_law_by_hand(wrapped):
    servo = DIJEServo(wrapped, gain=0.5, damping=0.0, explore_min=0, excitation=0.0)
    J = [[100.0, 0.0, 0.0], [0.0, 50.0, 0.0]]
    action = servo.act(_obs(J, [1.0] * 3, (10.0, 10.0), (12.0, 9.0)))
    # dq = 0.5 * J^+ (2, -1) = (0.01, -0.01, 0) rad; action = dq / max_dq (0.05)
    np.testing.assert_allclose(action, [0.2, -0.2, 0.0], atol=1e-6)
    assert not servo.exploring


def test_commands_are_planned_once_a_period_and_spread_over_it(wrapped):
    servo = DIJEServo(wrapped, gain=0.6, period=3, damping=0.0, explore_min=0, excitation=0.0)
    J = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0]]
    first = servo.act(_obs(J, [1.0] * 3, (0.0, 0.0), (5.0, 0.0)))
    np.testing.assert_allclose(first, [0.2, 0, 0], atol=1e-6)  # 0.6 * 0.05 rad / 3 frames / 0.05
    # the error changed, but the command holds until the period ends
    np.testing.assert_allclose(servo.act(_obs(J, [1.0] * 3, (4.0, 0.0), (5.0, 0.0))), first)
    np.testing.assert_allclose(servo.act(_obs(J, [1.0] * 3, (4.0, 0.0), (5.0, 0.0))), first)
    np.testing.assert_allclose(servo.act(_obs(J, [1.0] * 3, (4.0, 0.0), (5.0, 0.0))), [0.04, 0, 0], atol=1e-6)


def test_uninformative_jacobian_means_exploring(wrapped):
    servo = DIJEServo(wrapped, explore_min=2, explore_max=5)
    zero = _obs(np.zeros((2, 3)), [1e4] * 3, (0.0, 0.0), (50.0, 0.0))
    for _ in range(5):
        servo.act(zero)
        assert servo.exploring
    servo.act(zero)  # explore_max reached: servo with what it has (J = 0 gives dq = 0)
    assert not servo.exploring


def test_exploration_leaves_a_zero_jacobian_within_a_bounded_number_of_frames():
    env = dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0", distractor="walk"))
    try:
        servo = DIJEServo(env, seed=0)
        obs, _ = env.reset(seed=0)
        servo.reset()
        assert not obs["J_self"].any()
        frames = 0
        while servo.exploring:
            obs, *_ = env.step(servo.act(obs))
            frames += 1
            assert frames <= servo.explore_max + 1
        J = np.linalg.norm(obs["J_self"], 2)
        assert J > 50.0  # px/rad: the arm's J, learnt
        bound = max(servo.explore_std * J, np.sqrt(servo.explore_var))
        assert np.sqrt(obs["J_self_var"].max()) < bound  # and informative
    finally:
        env.close()


def test_oracle_reaches_the_target(wrapped):
    servo = OracleServo(wrapped)
    obs, info = wrapped.reset(seed=0)
    servo.reset()
    start = info["distance_px"]
    for _ in range(90):
        obs, _, _, _, info = wrapped.step(servo.act(obs))
        if info["success"]:
            break
    assert info["success"] and start > 10.0


def test_broyden_update_satisfies_the_secant_condition(wrapped):
    servo = BroydenServo(wrapped, w=1e4, r=1e-6)
    dq = np.array([0.01, -0.02, 0.005])
    dp = np.array([1.5, -0.7])
    servo.learn(dp, dq)
    np.testing.assert_allclose(servo.J @ dq, dp, rtol=1e-6)


def test_sparse_kalman_filter_learns_a_fixed_jacobian(wrapped):
    servo = SparseKalmanServo(wrapped, q=0.0)
    rng = np.random.default_rng(0)
    J_true = np.array([[120.0, -40.0, 10.0], [30.0, 80.0, -60.0]])
    for _ in range(60):
        dq = rng.normal(0, 0.02, 3)
        servo.learn(J_true @ dq + rng.normal(0, 0.05, 2), dq)
    assert np.linalg.norm(servo.J - J_true) / np.linalg.norm(J_true) < 0.02
    _, variance = servo.jacobian({})
    assert variance.max() < 100.0


def test_sparse_servos_start_again_when_p_self_is_redefined(wrapped):
    servo = BroydenServo(wrapped, explore_min=1)
    obs = _obs(np.zeros((2, 3)), [1.0] * 3, (10.0, 10.0), (20.0, 10.0))
    servo.act(obs)
    servo.learn(np.array([1.0, 0.0]), np.array([0.01, 0.0, 0.0]))
    servo.act(obs)
    assert not servo.exploring and servo.J.any()
    obs["self_point"] = np.array([100.0, 50.0], np.float32)
    servo.act(obs)
    assert servo.exploring and not servo.J.any()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gain": 0.0}, "gain must be"),
        ({"period": 0}, "period must be"),
        ({"damping": -1.0}, "damping must be"),
        ({"explore_min": 10, "explore_max": 5}, "explore_min must be"),
        ({"explore_var": float("nan")}, "explore_var must be"),
        ({"max_speed": 1.5}, "max_speed must be in"),
        ({"excitation": -0.01}, "excitation must be"),
        ({"excitation_period": (2.0, 1.0)}, "excitation_period must be"),
        ({"excitation_radius": float("inf")}, "excitation_radius must be"),
        ({"max_unconfirmed": -1}, "max_unconfirmed must be"),
        ({"max_unconfirmed": 2.5}, "max_unconfirmed must be"),
        ({"unconfirmed_rejected": 1.5}, "unconfirmed_rejected must be"),
        ({"unconfirmed_rejected": float("nan")}, "unconfirmed_rejected must be"),
        ({"home_speed": 0.0}, "home_speed must be"),
        ({"lag_model": "fixed"}, "unknown lag_model .fixed.; valid: ratio, slope"),
    ],
)
def test_bad_configuration_raises(wrapped, kwargs, match):
    with pytest.raises(ValueError, match=match):
        DIJEServo(wrapped, **kwargs)


def test_learning_servos_need_the_wrapper(make_reach):
    for cls in (DIJEServo, BroydenServo, SparseKalmanServo):
        with pytest.raises(ValueError, match="DIJEWrapper"):
            cls(make_reach())
    with pytest.raises(ValueError, match="unknown controller 'pid'; valid: dije, oracle"):
        make_controller("pid", make_reach(), 0)


@pytest.mark.parametrize("task", ["rake", "vacuum"])
def test_servo_episode_runs_on_the_tool_tasks(task):
    from dije_gym.baselines.bench.servo import summarize
    from dije_gym.tasks import task_id

    result = run_servo_episode("oracle", "walk", 0, task=task_id(task), frames=30, retarget_every=15)
    assert result["task"] == f"DIJE/{task.capitalize()}-v0" and len(result["segments"]) == 2
    assert summarize([result])[0]["task"] == result["task"]
    with pytest.raises(ValueError, match="unknown task 'mop'; valid: reach, rake, vacuum"):
        task_id("mop")


def test_servo_episode_reports_every_metric():
    """Long enough to explore, servo, be redefined and measure the label: every metric is a
    number (loose floors, seed 0)."""
    result = run_servo_episode("dije", "walk", 0, frames=100, retarget_every=50, redefine_at=70)
    assert len(result["segments"]) == 2 and result["trace"] is None
    assert 30 <= result["explored_frames"] < 70  # explore_min and on; then it servoed
    assert result["redefined_at"] == 70  # the elbow is in view at frame 70
    assert result["back_after_redefine"] is not None and result["first_success"] is not None
    assert result["track_error_px"] < 5.0 and 0.3 < result["label_iou"] <= 1.0
    assert np.isnan(result["tool_labelled"])  # Reach holds no tool
    assert 0.0 <= result["person_labelled"] < 0.3


def test_one_env_seed_reproduces_a_tool_episode():
    """No controller seed: the exploration takes one from the env's state after its reset, so
    a second run of the same env seed is the same episode, bit for bit, with a new env and
    servo or with the last episode's servo reset (however often it was reset before), and
    another env seed differs."""
    from dije_gym.baselines.runner import run_episode

    def make():
        return dije_gym.DIJEWrapper(gym.make("DIJE/Vacuum-v0", distractor="walk"), flow="dis")

    def episode(env, policy, seed):
        trace = []
        run_episode(env, policy, seed, 40, lambda k, obs, info: trace.append(obs["joint_pos"]))
        return np.array(trace)

    env = make()
    servo = DIJEServo(env)
    first = episode(env, servo, 5)
    servo.reset()
    np.testing.assert_array_equal(first, episode(env, servo, 5))
    other = make()
    np.testing.assert_array_equal(first, episode(other, DIJEServo(other), 5))
    assert not np.array_equal(first, episode(env, servo, 6))
    env.close()
    other.close()


def test_servo_summary_counts_successes_worst_seed_and_runaways():
    from dije_gym.baselines.bench.servo import format_summary, summarize

    def run(seed, reached, start, final, in_view=True):
        return {
            **{"task": "t", "controller": "c", "distractor": "d", "seed": seed, "track_error_px": 1.0},
            **{"explored_frames": None, "redefined_at": None, "back_after_redefine": None},
            "first_success": 5 if reached else None,
            "segments": [{"reached": reached, "start_px": start, "final_px": final}],
            **{"start_px": start, "final_px": final, "final_in_view": in_view},
            "runaway": not in_view or final > 2 * max(start, 6.0),
        }

    runs = [run(0, True, 50, 2), run(1, False, 40, 90), run(2, True, 60, 3, in_view=False)]
    (row,) = summarize(runs)
    assert row["first_reached"] == 2 and row["seeds"] == 3
    assert (row["worst_final_px"], row["worst_seed"]) == (90, 1)
    assert row["runaways"] == 2  # seed 1 ended at more than twice its start, seed 2 out of view
    assert "| 2/3 (67%) |" in format_summary([row])


def test_the_label_shares_count_the_parts_pixels_and_skip_the_frames_without_them():
    """The share of a part labelled is over the part's pixels (NaN where it is not in view),
    and the summary's median skips the episodes without one, as the table's dash does."""
    from dije_gym.baselines.bench.servo import format_summary, summarize
    from dije_gym.baselines.metrics import labelled_share

    label = np.zeros((4, 5), bool)
    label[:2] = True  # 10 pixels
    part = np.zeros((4, 5), bool)
    part[1:, 0] = True  # 3 pixels, 1 of them labelled
    assert labelled_share(label, part) == pytest.approx(1 / 3)
    assert np.isnan(labelled_share(label, np.zeros_like(part)))

    def run(seed, tool, person):
        return {
            **{"task": "t", "controller": "c", "distractor": "d", "seed": seed, "track_error_px": 1.0},
            **{"explored_frames": None, "redefined_at": None, "back_after_redefine": None},
            **{"first_success": None, "segments": [{"reached": False, "start_px": 9, "final_px": 9}]},
            **{"start_px": 9, "final_px": 9, "final_in_view": True, "runaway": False},
            **{"label_iou": 0.5, "tool_labelled": tool, "person_labelled": person},
        }

    (row,) = summarize([run(0, 0.2, np.nan), run(1, np.nan, np.nan), run(2, 0.4, np.nan)])
    assert row["tool_labelled"] == pytest.approx(0.3) and np.isnan(row["person_labelled"])
    assert "| 0.50 | 0.30 | - |" in format_summary([row])


@pytest.mark.parametrize("speed", [1.0, 2.0])
@pytest.mark.parametrize("lag_model", ["slope", "ratio"])
def test_the_gain_follows_the_measured_lag_and_speed_ratio(wrapped, speed, lag_model):
    """A servo whose joints trail their targets by 8 frames of their motion, plus a static
    offset of 0.03 rad (a held load), holds k_p d to LAG_MARGIN: the slope of the lead on the
    motion reads d = 8, the ratio |lead| / |dq| reads the offset as lag too (8 + 0.03 / |dq|).
    Where the point moves twice what J predicts for the measured joint motion (a dense J at
    half its size, as on a thin tool tip), the loop's gain would be twice the servo's, so the
    command halves as well."""
    from dije_gym.baselines.controllers.servo import LAG_MARGIN

    J = np.array([[100.0, 0.0, 0.0], [0.0, 100.0, 0.0]])
    servo = DIJEServo(wrapped, explore_min=0, excitation=0.0, lag_model=lag_model)
    point = np.array([10.0, 10.0])
    ratios = []
    for k in range(80):  # the point moves speed times what J says; the error stays
        dq = np.array([0.01 * (1.0 + 0.5 * np.sin(0.7 * k)), 0.0, 0.0], np.float32)
        point = point + speed * J @ dq
        lagging = _obs(J, [1.0] * 3, point, point + (2.0, -1.0))
        lagging["joint_delta"] = dq
        lagging["joint_target"] = np.array([0.03 + 8.0 * dq[0], 0.0, 0.0], np.float32)
        ratios.append(float(lagging["joint_target"][0]) / float(dq[0]))
        action = servo.act(lagging)
    if lag_model == "slope":
        assert servo.lag == pytest.approx(8.0, rel=1e-3)
    else:
        assert min(ratios) <= servo.lag <= max(ratios) and servo.lag > 10.0
    assert servo.speed_ratio == pytest.approx(speed, rel=1e-3)
    expected = LAG_MARGIN / servo.lag / speed * damped_pinv(J, 0.05) @ np.array([2.0, -1.0]) / servo.max_dq
    np.testing.assert_allclose(action, expected, rtol=1e-3)


def test_the_gain_is_cut_where_the_point_overshoots_and_recovers_after(wrapped):
    """The error reverses beyond OVERSHOOT_PX: the gain is cut once by GAIN_CUT (not again
    while the reversal is within OVERSHOOT_FRAMES), then recovers by GAIN_RECOVER a command
    once the error keeps its direction. A reversal within OVERSHOOT_PX of the target is the
    tracker's noise at a hold and cuts nothing; with ``adapt_gain=False`` nothing is cut."""
    from dije_gym.baselines.controllers.servo import (
        GAIN_CUT,
        GAIN_RECOVER,
        OVERSHOOT_FRAMES,
        OVERSHOOT_PX,
    )

    J = np.array([[100.0, 0.0, 0.0], [0.0, 100.0, 0.0]])
    target = np.array([100.0, 100.0])
    for adapt, beyond in (
        (True, OVERSHOOT_PX + 3.0),
        (True, OVERSHOOT_PX - 1.0),
        (False, OVERSHOOT_PX + 3.0),
    ):
        servo = DIJEServo(wrapped, explore_min=0, excitation=0.0, adapt_gain=adapt)
        scales, actions = [], []
        for k in range(2 * OVERSHOOT_FRAMES + 1):
            point = target - (10.0, 0.0) if k < OVERSHOOT_FRAMES else target + (beyond, 0.0)
            actions.append(servo.act(_obs(J, [1.0] * 3, point, target)))
            scales.append(servo._gain_scale)
        cut = adapt and beyond > OVERSHOOT_PX
        assert scales[:OVERSHOOT_FRAMES] == [1.0] * OVERSHOOT_FRAMES
        assert scales[OVERSHOOT_FRAMES:-1] == [GAIN_CUT if cut else 1.0] * OVERSHOOT_FRAMES
        assert scales[-1] == pytest.approx(GAIN_CUT * GAIN_RECOVER if cut else 1.0)
        full = 0.3 * damped_pinv(J, 0.05) @ np.array([-beyond, 0.0]) / servo.max_dq
        np.testing.assert_allclose(actions[OVERSHOOT_FRAMES], full * (GAIN_CUT if cut else 1.0), rtol=1e-4)


def test_the_image_speed_is_capped(wrapped):
    from dije_gym.baselines.controllers.servo import MAX_IMAGE_SPEED

    J = np.array([[400.0, 0.0, 0.0], [0.0, 400.0, 0.0]])
    servo = DIJEServo(wrapped, explore_min=0, excitation=0.0)
    action = servo.act(_obs(J, [1.0] * 3, (10.0, 10.0), (210.0, 10.0)))  # 200 px to go
    speed = np.linalg.norm(J @ (action * servo.max_dq))
    assert speed == pytest.approx(MAX_IMAGE_SPEED * 320, rel=1e-3)  # px a frame at 320 wide


@pytest.mark.parametrize("gain", [200.0, 2000.0])
def test_the_babbling_is_sized_from_the_measured_image_gain(wrapped, gain):
    """The point moves gain |dq| px for a joint motion dq: the babbling's speed and box shrink
    as the gain grows, so that the point moves explore_image_speed of the image a frame."""
    servo = DIJEServo(wrapped, explore_min=50)
    dq = np.array([0.004, -0.002, 0.001])
    point = np.array([160.0, 120.0])
    for _ in range(30):
        obs = _obs(np.zeros((2, 3)), [1e4] * 3, point, (50.0, 50.0))
        obs["joint_delta"] = dq.astype(np.float32)
        servo.act(obs)
        point = point + (gain * np.linalg.norm(dq), 0.0)
    assert servo.image_gain == pytest.approx(gain, rel=1e-3)
    per_joint = servo.explore_image_speed * 320 / (gain * np.sqrt(3))  # rad a frame
    assert servo._babble.speed == pytest.approx(min(servo.explore_speed, per_joint / servo.max_dq), rel=1e-4)
    spread = min(servo.explore_spread, 0.1 * 320 / (gain * np.sqrt(3)))
    assert servo._babble.spread == pytest.approx(spread, rel=1e-4)


def test_the_babbling_turns_back_near_the_image_border(wrapped):
    """Near the border the babbling heads for its centre (the start angles), exactly; the same
    servo state with the point mid-image heads for its random target instead."""
    servos = [DIJEServo(wrapped, explore_min=50, seed=3) for _ in range(2)]
    obs = _obs(np.zeros((2, 3)), [1e4] * 3, (160.0, 120.0), (50.0, 50.0))
    for servo in servos:
        servo.act(obs)  # the babbling's centre: these joint angles (0)
    obs["joint_pos"] = np.array([0.002, -0.001, 0.0015], np.float32)
    mid = servos[0].act(obs)
    obs["p_self_est"] = np.array([316.0, 120.0], np.float32)  # 3 px from the right edge
    border = servos[1].act(obs)
    babble = servos[1]._babble
    expected = np.clip(-obs["joint_pos"] / babble.max_dq, -babble.speed, babble.speed)
    np.testing.assert_allclose(border, expected, rtol=1e-6)
    assert np.abs(expected).max() < babble.speed  # not at the speed limit: the target itself
    assert not np.allclose(mid, border)


def test_a_point_that_stops_following_the_joints_is_lost_and_the_servo_holds(wrapped):
    """J says the point moves 4 px a frame for the measured joint motion, the tracked point
    stands still (the tracker slipped onto the background): the servo stops commanding."""
    J = np.array([[400.0, 0.0, 0.0], [0.0, 400.0, 0.0]])
    servo = DIJEServo(wrapped, explore_min=0, excitation=0.0)
    obs = _obs(J, [1.0] * 3, (100.0, 100.0), (200.0, 100.0))
    obs["joint_delta"] = np.array([0.01, 0.0, 0.0], np.float32)
    assert np.any(servo.act(obs) != 0) and not servo.lost
    for _ in range(40):
        action = servo.act(obs)
    assert servo.lost and servo.response < 0.1
    np.testing.assert_array_equal(action, 0.0)
    obs["self_point"] = np.array([5.0, 5.0], np.float32)  # the user gives a new point
    assert np.any(servo.act(obs) != 0) and not servo.lost


@pytest.mark.parametrize(
    "still_point_test, target, unmatched, lost",
    [
        (True, (300.0, 100.0), UNCONFIRMED_FRAMES, True),
        (False, (300.0, 100.0), UNCONFIRMED_FRAMES, False),
        (True, (105.0, 100.0), UNCONFIRMED_FRAMES, False),  # within the excitation radius
        (True, (300.0, 100.0), UNCONFIRMED_FRAMES - 1, False),  # its key matched since
    ],
)
def test_a_point_that_stands_still_where_j_is_the_backgrounds_is_lost(
    wrapped, still_point_test, target, unmatched, lost
):
    """J at the tracked point is the background's (near 0: the response test, which compares
    the point's motion with J's prediction, has nothing to compare), the joints move 0.01 rad a
    frame, which by the gain measured while exploring (400 px/rad) moves the point 4 px, the
    point stands still and its key has not matched for ``UNCONFIRMED_FRAMES`` frames: lost,
    and the servo holds. Not with the test off, nor within the excitation radius of the
    target, where the dither keeps to J's null space, nor where the key still matched (a tool
    head the floor holds still)."""
    J = np.array([[0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    servo = DIJEServo(wrapped, explore_min=0, excitation=0.0, still_point_test=still_point_test)
    servo.image_gain, servo._gain_seen = 400.0, True
    wrapped.tracker.unmatched = unmatched
    obs = _obs(J, [1.0] * 3, (100.0, 100.0), target)
    obs["joint_delta"] = np.array([0.01, 0.0, 0.0], np.float32)
    for _ in range(40):
        action = servo.act(obs)
    assert servo.lost == lost and servo.response == 1.0  # J's own test never saw enough motion
    assert (servo.gain_response < 0.1) == (still_point_test and target[0] > 200)
    if lost:
        np.testing.assert_array_equal(action, 0.0)


def _explored_away(wrapped, point, **kwargs):
    """A servo (``kwargs``) whose two frames of exploration, with J = 400 px/rad on two joints,
    ended 0.05 rad (one max_dq) from the start angles and targets (0) on every joint, the point
    tracked at ``point`` and its target at (200, 100); and the observation of that frame."""
    J = np.array([[400.0, 0.0, 0.0], [0.0, 400.0, 0.0]])
    servo = DIJEServo(wrapped, explore_min=2, excitation=0.0, **kwargs)
    obs = _obs(J, [1.0] * 3, point, (200.0, 100.0))
    servo.act(obs)  # the start: these angles and targets
    obs["joint_pos"] = obs["joint_target"] = np.full(3, 0.05, np.float32)
    servo.act(obs)
    return servo, obs


@pytest.mark.parametrize(
    "return_home, point, returns",
    [(True, (100.0, 100.0), True), (False, (100.0, 100.0), False), (True, (20.0, 20.0), False)],
)
def test_after_exploring_a_doubtful_track_returns_to_the_start_before_servoing(
    wrapped, return_home, point, returns
):
    """The exploration ends away from the start (0.05 rad on every joint, where J predicts the
    point 20 px right and 20 px down of where it was given, at 0, 0). Tracked at (100, 100),
    the point disagrees: the joint targets go back to those of the start and, once the joints
    stand still at the start angles (where the tracker puts the point back where it was
    given), the servo law takes over. Tracked at (20, 20), it agrees: no return."""
    servo, obs = _explored_away(wrapped, point, return_home=return_home)
    action = servo.act(obs)  # the exploration is over
    if not returns:
        assert not servo.homing and action[0] > 0  # towards the target (+u)
        return
    assert servo.homing and np.all(action < 0)  # back towards the start's targets
    obs["joint_pos"] = obs["joint_target"] = np.zeros(3, np.float32)
    for _ in range(HOME_STILL_FRAMES - 1):
        np.testing.assert_array_equal(servo.act(obs), 0.0)  # there; settling
        assert servo.homing
    action = servo.act(obs)
    assert not servo.homing and action[0] > 0


@pytest.mark.parametrize("own_track_check, returns", [(True, False), (False, True)])
def test_after_exploring_the_track_is_judged_by_the_points_own_jacobian(wrapped, own_track_check, returns):
    """J_self at a thin tip comes out at half its size: it puts the point 20 px right and down
    of where it was given, the point's own J (learnt by the tracker from the track) 40 px, and
    the point was tracked there. Judged by the own J the track agrees and the servo servos on;
    by J_self (``own_track_check=False``) it returns to the start."""
    from dije_gym.tracking import _PointJacobian

    own = _PointJacobian(3, 1.0, 0.9, 0.05)
    own.J = np.array([[800.0, 0.0, 0.0], [0.0, 800.0, 0.0]])
    wrapped.tracker._local = own
    np.testing.assert_array_equal(wrapped.tracker.own_jacobian, own.J)
    servo, obs = _explored_away(wrapped, (40.0, 40.0), own_track_check=own_track_check)
    action = servo.act(obs)  # the exploration is over
    assert servo.homing == returns
    assert np.all(action < 0) if returns else action[0] > 0


@pytest.mark.parametrize(
    "unconfirmed, rejected, kwargs, returns",
    [
        (UNCONFIRMED_FRAMES - 1, UNCONFIRMED_FRAMES - 1, {}, False),
        (UNCONFIRMED_FRAMES, UNCONFIRMED_FRAMES, {}, True),
        (UNCONFIRMED_FRAMES, 3, {}, True),  # 3 of 16 rejected: at least UNCONFIRMED_REJECTED
        (UNCONFIRMED_FRAMES, 2, {}, False),  # the flow agreed on 14 of 16: a good track
        (UNCONFIRMED_FRAMES, 0, {"unconfirmed_rejected": 0.0}, True),  # the count alone
        (UNCONFIRMED_FRAMES, UNCONFIRMED_FRAMES, {"max_unconfirmed": 0}, False),
    ],
)
def test_a_track_its_appearance_no_longer_confirms_is_lost_and_the_servo_returns(
    wrapped, unconfirmed, rejected, kwargs, returns
):
    """The point follows the joints as J predicts (the response test sees nothing wrong), but
    the tracker has carried it ``max_unconfirmed`` moving frames without its key matching,
    its flow rejected on ``UNCONFIRMED_REJECTED`` of them or more: the servo treats it as lost
    and heads back to the start angles; one frame fewer, fewer rejections, or with the test
    off (0), it servos on."""
    assert 2 < UNCONFIRMED_REJECTED * UNCONFIRMED_FRAMES <= 3
    servo, obs = _explored_away(wrapped, (20.0, 20.0), **kwargs)
    assert servo.act(obs)[0] > 0 and not servo.homing  # the track agrees: servoing
    wrapped.tracker.unconfirmed = unconfirmed
    wrapped.tracker.unconfirmed_rejected = rejected
    action = servo.act(obs)
    assert servo.homing == returns and servo.lost == returns
    assert np.all(action < 0) if returns else action[0] > 0


def test_after_a_return_the_unconfirmed_frames_count_afresh(wrapped):
    """The unconfirmed test sends the servo home; the joints cannot get back within the loop
    closure's reach (a heavy tool's sag), so the return is given up after ``HOME_MAX`` frames
    with the tracker's count as it was. The servo servos on, and is lost again only once the
    tracker has carried the point ``max_unconfirmed`` more frames without a match."""
    servo, obs = _explored_away(wrapped, (20.0, 20.0))
    servo.act(obs)
    tracker = wrapped.tracker
    tracker.unconfirmed = tracker.unconfirmed_rejected = UNCONFIRMED_FRAMES
    servo.act(obs)
    assert servo.homing and servo.lost
    for _ in range(HOME_MAX + 1):  # the joints stay 0.05 rad from the start
        servo.act(obs)
    assert not servo.homing and not servo.lost
    assert servo.act(obs)[0] > 0 and not servo.homing  # servoing, the old count discounted
    tracker.unconfirmed = tracker.unconfirmed_rejected = 2 * UNCONFIRMED_FRAMES - 1
    servo.act(obs)
    assert not servo.lost
    tracker.unconfirmed = tracker.unconfirmed_rejected = 2 * UNCONFIRMED_FRAMES
    servo.act(obs)
    assert servo.lost and servo.homing
    tracker.unconfirmed = tracker.unconfirmed_rejected = 0  # a match: the tracker counts afresh
    assert servo._unconfirmed() is False and servo._unconfirmed_base == (0, 0)


def test_after_a_redefinition_a_lost_point_returns_to_where_the_new_point_was_given(wrapped):
    """The user redefines the point at joint angles 0.05 (targets 0.06): a lost track of the
    new point heads back there, where the tracker closes its loop for that point, not to the
    start angles, and the new point has its own HOME_MAX_TIMES returns."""
    from dije_gym.baselines.controllers.servo import HOME_MAX_TIMES

    servo, obs = _explored_away(wrapped, (20.0, 20.0))
    servo.act(obs)  # explored; the track agrees: servoing
    servo._homed = HOME_MAX_TIMES  # the first point used its returns
    obs["self_point"] = np.array([30.0, 40.0], np.float32)
    obs["joint_target"] = np.full(3, 0.06, np.float32)
    assert servo.act(obs)[0] > 0 and not servo.homing  # the new point, servoed from here
    obs["joint_pos"], obs["joint_target"] = np.full(3, 0.1, np.float32), np.full(3, 0.11, np.float32)
    wrapped.tracker.unconfirmed = wrapped.tracker.unconfirmed_rejected = UNCONFIRMED_FRAMES
    action = servo.act(obs)
    assert servo.homing and servo._homed == 1
    np.testing.assert_allclose(action, -servo._babble.speed, rtol=1e-6)  # towards 0.06
    wrapped.tracker.unconfirmed = wrapped.tracker.unconfirmed_rejected = 0
    obs["joint_pos"], obs["joint_target"] = np.full(3, 0.05, np.float32), np.full(3, 0.06, np.float32)
    for _ in range(HOME_STILL_FRAMES):
        action = servo.act(obs)
    assert not servo.homing and not servo.lost and action[0] > 0  # back, servoing again


@pytest.mark.parametrize("home_speed", [None, 1.0])
def test_the_return_goes_at_the_babblings_speed_or_at_home_speed(wrapped, home_speed):
    """Exploring ended 0.05 rad (one max_dq) from the start's targets on every joint: the first
    return action is the babbling's speed (sized from the measured gain, below 1) unless
    ``home_speed`` sets it."""
    servo, obs = _explored_away(wrapped, (100.0, 100.0), home_speed=home_speed)
    action = servo.act(obs)
    assert servo.homing
    expected = servo._babble.speed if home_speed is None else home_speed
    assert expected < 1.0 or home_speed == 1.0
    np.testing.assert_allclose(action, -expected, rtol=1e-6)


@pytest.mark.parametrize("own_null_space", [True, False])
def test_on_target_the_dither_keeps_to_the_null_space_of_the_points_own_j(make_reach, own_null_space):
    """J_self (the dense J at the point) is off; the tracker has learnt the point's own J from
    its track. On the target the DIJE servo's dither keeps to the null space of J_self fused
    with it (here, with the own J's variance far below the dense one's, the own J), and with
    ``own_null_space=False`` to J_self's; the command itself follows J_self either way."""
    from dije_gym.tracking import _PointJacobian

    env = dije_gym.DIJEWrapper(make_reach())
    n = env.action_space.shape[0]
    dense = np.zeros((2, n))
    dense[0, 0], dense[1, 1] = 300.0, 200.0
    own = dense.copy()
    own[0, 2], own[1, 3] = 150.0, -120.0  # the joints the dense J misses at a thin tip
    tracker = env.get_wrapper_attr("tracker")
    tracker._local = _PointJacobian(n, 1e-12, 1.0 - 1.0 / 30.0, 0.05)
    tracker._local.J = own
    servo = DIJEServo(env, explore_min=0, damping=0.0, seed=3, own_null_space=own_null_space)
    servo.image_gain, servo._gain_seen = 400.0, True
    obs = _obs(dense, [1e-3] * n, (100.0, 100.0), (100.0, 100.0))
    for key in ("joint_pos", "joint_delta", "joint_target"):
        obs[key] = np.zeros(n, np.float32)
    dither = np.array([servo.act(obs) * servo.max_dq for _ in range(60)])
    kept, other = (own, dense) if own_null_space else (dense, own)
    np.testing.assert_allclose(dither @ kept.T, 0.0, atol=1e-6)
    assert np.abs(dither @ other.T).max() > 1e-3  # px a frame: the other J's null space differs
    env.close()


def test_the_joints_are_held_to_the_image_speed_the_measured_gain_allows(wrapped):
    """A J estimated 100 times too small (the background's) would command the largest
    increments; the image gain seen while exploring bounds the joint speed."""
    servo = DIJEServo(wrapped, explore_min=0, excitation=0.0)
    servo.image_gain, servo._gain_seen = 400.0, True
    J = np.array([[4.0, 0.0, 0.0], [0.0, 4.0, 0.0]])
    action = servo.act(_obs(J, [1e-3] * 3, (100.0, 100.0), (300.0, 100.0)))
    assert not servo.exploring
    joint_speed = np.linalg.norm(action * servo.max_dq)
    assert joint_speed == pytest.approx(servo.max_image_speed / 400.0, rel=1e-3)


def test_the_dither_excites_every_direction_and_keeps_the_point_on_its_target(make_reach):
    """After the exploration every joint follows a cosine of its own period: far from the
    target the dither's directions span the joint space (persistent excitation); on the
    target it keeps to the null space of the point's J (J times it is zero), which it still
    spans; its size follows the measured image gain."""
    env = dije_gym.DIJEWrapper(make_reach())
    n = env.action_space.shape[0]
    J = np.zeros((2, n))
    J[0, 0], J[1, 1], J[0, 2] = 300.0, 200.0, 100.0
    J_far = J * 1e-4  # so small a J that the command to a far target is negligible beside the dither

    def run(excitation, J, target, redefine=False):
        servo = DIJEServo(env, explore_min=0, damping=0.0, excitation=excitation, seed=3)
        servo.image_gain, servo._gain_seen = 400.0, True
        obs = _obs(J, [1e-3] * n, (100.0, 100.0), target)
        for key in ("joint_pos", "joint_delta", "joint_target"):
            obs[key] = np.zeros(n, np.float32)
        if redefine:
            servo.act(obs)
            obs["self_point"] = np.array([7.0, 7.0], np.float32)
        return np.array([servo.act(obs) * servo.max_dq for _ in range(120)])

    on_target = (100.0, 100.0)
    np.testing.assert_array_equal(run(0.0, J, on_target), 0.0)
    dither = run(0.004, J, on_target)
    np.testing.assert_array_equal(dither, run(0.004, J, on_target))  # same seed, same dither
    np.testing.assert_allclose(dither @ J.T, 0.0, atol=1e-6)
    full = 0.004 * 320 / 400.0  # rad a frame
    rms = np.sqrt(np.mean(np.sum(dither**2, axis=1)))
    assert 0.3 * full < rms < full
    singular = np.linalg.svd(dither, compute_uv=False)
    assert singular[n - 3] > 0.2 * singular[0]  # both null-space directions are excited
    # a redefined point that moves further per radian than the explored one (sigma_max(4 J) ~
    # 1300 px/rad, above the 400 measured): a dither as much smaller
    strong = run(0.004, 4 * J, on_target, redefine=True)
    ratio = np.sqrt(np.mean(np.sum(strong**2, axis=1))) / rms
    assert ratio == pytest.approx(400.0 / np.linalg.norm(4 * J, 2), rel=0.05)
    np.testing.assert_array_equal(run(0.004, 4 * J, on_target), run(0.004, 4 * J, on_target))
    assert np.sqrt(np.mean(np.sum(run(0.004, 4 * J, on_target) ** 2, axis=1))) == pytest.approx(rms, rel=0.05)
    far = run(0.004, J_far, (300.0, 100.0)) - run(0.0, J_far, (300.0, 100.0))
    assert np.sqrt(np.mean(np.sum(far**2, axis=1))) == pytest.approx(full, rel=0.3)
    singular = np.linalg.svd(far, compute_uv=False)
    assert singular[n - 1] > 0.2 * singular[0]  # every direction
    env.close()
