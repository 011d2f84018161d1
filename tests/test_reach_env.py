"""DIJE/Reach-v0: API checks, determinism, bad input, reward and success bookkeeping."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from conftest import rollout
from dije_gym.envs import DISTRACTOR_MODES
from dije_gym.envs.physics import ROBOT_JOINTS
from dije_gym.envs.targets import joint_space_target


def test_gymnasium_check_env_with_warnings_as_errors(make_reach):
    env = make_reach(distractor="walk", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


def test_sb3_check_env(make_reach):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make_reach(distractor="chair")
    sb3_check_env(env.unwrapped, warn=True)


def test_spaces_and_defaults(make_reach):
    env = make_reach()
    u = env.unwrapped
    assert u.active_joints == ("l_shoulder_p", "l_shoulder_r", "l_shoulder_y", "l_elbow_p")
    assert u.camera_name == "head_cam"
    assert u.metadata["render_fps"] == 30 and abs(u.dt - 1 / 30) < 1e-12
    assert abs(u.model.cam_fovy[u.model.camera("head_cam").id] - 49.5) < 1e-9
    assert env.spec.max_episode_steps == 600
    obs, info = env.reset(seed=0)
    assert obs["image"].shape == (240, 320, 3) and obs["image"].dtype == np.uint8
    assert obs["image"].std() > 10  # textured, lit, not blank
    for key in ("joint_pos", "joint_delta"):
        assert obs[key].shape == (4,) and obs[key].dtype == np.float32
    np.testing.assert_array_equal(obs["joint_delta"], 0)
    np.testing.assert_allclose(obs["self_point"], info["p_self"], atol=1e-4)
    assert u.success_px == 6.0


def test_image_size_is_configurable_and_success_px_scales(make_reach):
    env = make_reach(width=640, height=480)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (480, 640, 3)
    assert env.unwrapped.success_px == 12.0


def test_same_seed_same_bits_with_distractor(make_reach):
    a = rollout(make_reach(distractor="walk"), seed=3, steps=100)
    b = rollout(make_reach(distractor="walk"), seed=3, steps=100)
    for oa, ob in zip(a, b, strict=True):
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])


def test_different_seeds_differ(make_reach):
    a = rollout(make_reach(distractor="walk"), seed=1, steps=5)
    b = rollout(make_reach(distractor="walk"), seed=2, steps=5)
    assert not np.array_equal(a[0]["target"], b[0]["target"])
    assert not np.array_equal(a[-1]["image"], b[-1]["image"])


def test_pickle_roundtrip_reproduces_the_env(make_reach):
    env = make_reach(distractor="wave", width=96, height=72)
    clone = pickle.loads(pickle.dumps(env))
    try:
        oa, _ = env.reset(seed=5)
        ob, _ = clone.reset(seed=5)
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])
        assert clone.unwrapped.distractor.mode == "wave"
    finally:
        clone.close()


def test_close_twice(make_reach):
    env = make_reach()
    env.reset(seed=0)
    env.close()
    env.close()  # a no-op, not an error
    assert env.unwrapped._closed
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)


@pytest.mark.parametrize("mode", DISTRACTOR_MODES)
def test_one_second_of_random_control_without_mujoco_warnings(make_reach, mode):
    env = make_reach(distractor=mode)
    rollout(env, seed=0, steps=30)
    physics = env.unwrapped.physics
    assert physics.warnings() == {}
    assert np.all(np.isfinite(env.unwrapped.data.qpos))


def test_action_moves_joint_targets_by_max_dq(make_reach):
    env = make_reach(max_dq=0.02)
    env.reset(seed=0)
    u = env.unwrapped
    before = u.servo_targets()
    env.step(np.array([1, -1, 0.5, 0], np.float32))
    np.testing.assert_allclose(u.servo_targets() - before, [0.02, -0.02, 0.01, 0], atol=1e-12)
    # actions beyond [-1, 1] are clipped, and the targets to the joint range
    for _ in range(400):
        env.step(np.array([5, 5, 5, 5], np.float32))
    np.testing.assert_allclose(u.servo_targets(), u.joint_range[:, 1])


def test_joint_delta_is_the_measured_displacement(make_reach):
    env = make_reach()
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.ones(4, np.float32))
    np.testing.assert_allclose(obs1["joint_delta"], obs1["joint_pos"] - obs0["joint_pos"], atol=1e-6)
    assert np.all(obs1["joint_delta"][:3] > 0)


def test_reward_is_the_sum_of_its_terms_and_success_needs_ten_frames(make_reach):
    env = make_reach()
    u = env.unwrapped
    env.reset(seed=0)
    # Put the target on the wrist's current pixel: within tolerance from the first frame on.
    target = u.project_site("l_wrist").astype(np.float32)
    env.reset(seed=0, options={"target": target})
    successes = []
    for _ in range(12):
        _, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        assert reward == info["reward_dist"] + info["reward_success"]
        expected = -info["distance_px"] / np.hypot(320, 240)
        assert info["reward_dist"] == pytest.approx(expected)
        assert info["within_success_px"] and info["reward_success"] == 1.0
        successes.append(info["success"])
        assert not terminated and not truncated
    assert successes == [False] * 9 + [True] * 3


def test_targets_are_inside_the_margin_and_retarget(make_reach):
    env = make_reach(retarget_every=5)
    targets = set()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        for _ in range(10):
            obs, *_ = env.step(np.zeros(4, np.float32))
            t = obs["target"]
            assert 32 <= t[0] <= 287 and 24 <= t[1] <= 215
            targets.add(tuple(t))
    assert len(targets) >= 10  # a new target every 5 frames


def test_targets_keep_the_least_distance_from_the_point(make_reach):
    env = make_reach(retarget_every=5, min_target_distance=0.3)
    distances = []
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        distances.append(info["distance_px"])
        for _ in range(5):
            obs, _, _, _, info = env.step(np.zeros(4, np.float32))
        distances.append(info["distance_px"])  # the frame's new target, drawn from where it is
    assert min(distances) >= 0.3 * 320, distances


def test_self_point_redefinition_switches_to_the_elbow(make_reach):
    env = make_reach(redefine_self_at=3)
    obs, info = env.reset(seed=0)
    assert info["self_site"] == "l_wrist"
    for _ in range(3):
        obs, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["self_site"] == "l_elbow"
    np.testing.assert_allclose(obs["self_point"], info["p_self"], atol=1e-3)
    obs, info = env.reset(seed=0)
    assert info["self_site"] == "l_wrist"


def test_any_active_joint_subset(make_reach):
    env = make_reach(active_joints=["r_elbow_p", "l_wrist_p", "neck_y"], self_site="l_hand")
    obs, _ = env.reset(seed=0)
    assert obs["joint_pos"].shape == (3,) and env.action_space.shape == (3,)
    start = obs["joint_target"].copy()
    for _ in range(5):
        obs, *_ = env.step(np.array([0.3, -0.2, 0.0], np.float32))
    # each active joint's servo target moved by its actions times max_dq, and the joints follow
    np.testing.assert_allclose(obs["joint_target"] - start, [0.075, -0.05, 0.0], atol=1e-6)
    assert obs["joint_delta"][0] > 0 and obs["joint_delta"][1] < 0


def test_costly_render_options_change_only_the_colour_image(make_reach):
    plain = make_reach(width=160, height=120)
    fancy = make_reach(width=160, height=120, shadows=True, multisample=True)
    a, _ = plain.reset(seed=0)
    b, _ = fancy.reset(seed=0)
    assert a["image"].shape == b["image"].shape
    assert np.abs(a["image"].astype(int) - b["image"].astype(int)).mean() > 1.0
    ga, gb = plain.unwrapped.ground_truth(), fancy.unwrapped.ground_truth()
    np.testing.assert_array_equal(ga.body_id, gb.body_id)
    np.testing.assert_array_equal(ga.jacobian, gb.jacobian)


def test_render_draws_markers(make_reach):
    env = make_reach(render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    frame = env.render()
    assert frame.shape == obs["image"].shape
    u, v = np.rint(info["p_self"]).astype(int)
    assert not np.array_equal(frame[v, u], obs["image"][v, u])
    env = make_reach()
    env.reset(seed=0)
    assert env.render() is None


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action, match",
    [
        (np.zeros(3, np.float32), r"shape \(3,\).*\(4,\)"),
        (np.zeros((4, 1), np.float32), "shape"),
        (np.array([0, np.nan, 0, 0], np.float32), "NaN or inf at indices \\[1\\]"),
        (np.array([np.inf, 0, 0, -np.inf], np.float32), "NaN or inf at indices \\[0, 3\\]"),
    ],
)
def test_bad_actions_raise_and_leave_state_untouched(make_reach, action, match):
    env = make_reach()
    env.reset(seed=0)
    u = env.unwrapped
    qpos, ctrl, frame = u.data.qpos.copy(), u.data.ctrl.copy(), u.frame
    with pytest.raises(ValueError, match=match):
        env.step(action)
    np.testing.assert_array_equal(u.data.qpos, qpos)
    np.testing.assert_array_equal(u.data.ctrl, ctrl)
    assert u.frame == frame


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"active_joints": ["l_shoulder_p", "l_knee"]},
            "unknown joints \\['l_knee'\\].*valid joints: .*l_shoulder_p",
        ),
        ({"active_joints": []}, "active_joints"),
        ({"active_joints": ["l_elbow_p", "l_elbow_p"]}, "distinct"),
        ({"width": 0}, "width must be in 1..4096"),
        ({"height": -5}, "height must be in 1..4096"),
        ({"width": 100000}, "width must be in 1..4096"),
        ({"width": 32.5}, "width must be an int"),
        ({"distractor": "dance"}, "none, walk, chair, wave"),
        ({"self_site": "nose"}, "valid sites: .*l_wrist"),
        ({"max_dq": float("nan")}, "max_dq"),
        ({"retarget_every": 0}, "retarget_every"),
        ({"retarget_every": True}, "retarget_every"),
        ({"max_dq": "0.1"}, "max_dq must be a finite number"),
        ({"max_dq": -0.1}, "max_dq"),
        ({"success_px": float("nan")}, "success_px"),
        ({"success_px": -1}, "success_px"),
        ({"target_margin": 0.5}, "target_margin must be below 0.5"),
        ({"target_joint_spread": 0}, "target_joint_spread"),
        ({"reset_noise_scale": -1}, "reset_noise_scale"),
        ({"min_target_distance": -0.1}, "min_target_distance"),
        ({"active_joints": "l_elbow_p"}, "list of joint names"),
        ({"redefine_self_site": "knee"}, "valid sites"),
        ({"min_target_distance": 3.0}, "further than any target inside the 10% margin"),
        ({"width": 1, "height": 1}, "1x1 image inside a 10% margin leaves no pixel"),
        ({"shadows": "no"}, "shadows must be True or False"),
        ({"tool_texture": 1}, "tool_texture must be True or False"),
    ],
)
def test_bad_arguments_raise_with_the_valid_choices(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("DIJE/Reach-v0", **kwargs)


def test_unsupported_render_mode_raises():
    from dije_gym.envs import ReachEnv

    with pytest.raises(ValueError, match="rgb_array"):
        ReachEnv(render_mode="human")


def test_bad_reset_options_raise_and_leave_state_untouched(make_reach):
    env = make_reach(distractor="walk")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.ones(4, np.float32))
    u = env.unwrapped
    qpos, frame, target = u.data.qpos.copy(), u.frame, u.target
    rng_state = u.np_random.bit_generator.state
    with pytest.raises(ValueError, match="inside the 320x240 image"):
        env.reset(seed=1, options={"target": (400.0, 10.0)})
    with pytest.raises(ValueError, match="valid options: \\['target'\\]"):
        env.reset(seed=1, options={"targt": (100.0, 10.0)})
    np.testing.assert_array_equal(u.data.qpos, qpos)
    np.testing.assert_array_equal(u.target, target)
    assert u.frame == frame and u.np_random.bit_generator.state == rng_state


def test_use_after_close_raises(make_reach):
    env = make_reach()
    env.reset(seed=0)
    env.close()
    for call in (
        lambda: env.unwrapped.step(np.zeros(4)),
        lambda: env.unwrapped.reset(seed=0),
        env.unwrapped.ground_truth,
    ):
        with pytest.raises(RuntimeError, match="closed"):
            call()


def test_robot_joint_names_follow_the_paper():
    for side in "lr":
        for j in ("shoulder_p", "shoulder_r", "shoulder_y", "elbow_p", "elbow_y", "wrist_r", "wrist_p"):
            assert f"{side}_{j}" in ROBOT_JOINTS


def test_a_target_is_found_even_when_the_arm_wandered_out_of_view(make_reach):
    """Targets are drawn near the current configuration, then near the task posture; and a
    redefinition waits until the new point is in view."""
    env = make_reach(self_site="l_elbow", retarget_every=1, redefine_self_at=1, redefine_self_site="l_wrist")
    env.reset(seed=0)
    u = env.unwrapped
    far = u.joint_range[:, 0]  # every active joint at its lower limit: the elbow leaves the view
    u.data.qpos[u.physics.qpos_index(u.active_joints)] = far
    u.data.ctrl[u.physics.actuator_index(u.active_joints)] = far
    obs, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["self_site"] == "l_elbow" and not info["self_in_view"]
    assert 32 <= obs["target"][0] <= 287 and 24 <= obs["target"][1] <= 215
    wu, wv = u.project_site("l_wrist")
    assert not (0 <= wu <= 319 and 0 <= wv <= 239)  # the wrist is out of view too: no click yet


def test_redefinition_draws_a_target_for_the_new_point(make_reach):
    env = make_reach(redefine_self_at=3)
    obs, _ = env.reset(seed=0)
    before = obs["target"].copy()
    for _ in range(3):
        obs, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["self_site"] == "l_elbow"
    assert not np.array_equal(obs["target"], before)


def test_a_target_is_drawn_from_the_whole_range_where_no_centre_shows_one():
    # The point projects inside the margin only for the first joint above 2.5 rad: neither
    # centre's box (0.5 rad around 0 and around 1) holds such angles, the joints' range does.
    joint_range = np.array([[-3.0, 3.0], [-1.0, 1.0]])
    accept = lambda uv: uv[0] > 2.5  # noqa: E731
    project = lambda q: np.array([q[0], q[1]])  # noqa: E731
    rng = np.random.default_rng(0)
    uv = joint_space_target(rng, (np.zeros(2), np.ones(2)), joint_range, 0.5, project, accept)
    assert uv is not None and uv[0] > 2.5 and uv.dtype == np.float32
    # Where nothing in the range is accepted, None (the env's error then names what to change).
    assert joint_space_target(rng, (np.zeros(2),), joint_range, 0.5, project, lambda uv: False) is None


def test_a_target_no_draw_can_place_keeps_the_step_whole(make_reach):
    """Far targets redrawn every 5 frames: where a draw finds none the step still happens in
    full (a fresh image, the frame counted) and the point keeps its target, with a warning."""
    env = make_reach(min_target_distance=0.45, retarget_every=5)
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(300):
        target, image, frame = obs["target"], obs["image"], info["frame"]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            obs, _, _, _, info = env.step(rng.uniform(-1, 1, 4))
        if caught:
            break
    assert [w.category for w in caught] == [RuntimeWarning]
    assert "no reachable target" in str(caught[0].message) and "current target is kept" in str(
        caught[0].message
    )
    assert info["frame"] == frame + 1 and info["frame"] % 5 == 0
    np.testing.assert_array_equal(obs["target"], target)
    assert not np.array_equal(obs["image"], image)
    obs, _, _, _, info = env.step(np.zeros(4))
    assert info["frame"] == frame + 2
