"""``TaskConfig``: a task's definition, validated once; postures from the MJCF keyframes."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import dije_gym  # noqa: F401  (registers the envs)
from dije_gym.envs import RakeEnv, ReachEnv, VacuumEnv
from dije_gym.envs.physics import ROBOT_JOINTS


def test_make_kwargs_replace_the_task_defaults():
    env = gym.make("DIJE/Reach-v0", max_dq=0.02, width=160, height=120, active_joints=["l_elbow_p"])
    config = env.unwrapped.config
    assert config.max_dq == 0.02 and config.active_joints == ("l_elbow_p",)
    assert config.self_site == "l_wrist"  # untouched default
    assert env.unwrapped.success_px == pytest.approx(3.0)  # 6 px at 320 wide, scaled
    assert ReachEnv.default_config.max_dq == 0.05  # the class default is not changed
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.max_dq = 1.0
    env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"max_dqq": 0.1}, "unknown keyword arguments \\['max_dqq'\\]; valid: distractor, width"),
        ({"width": 0}, "width must be in 1..4096"),
        ({"active_joints": "l_elbow_p"}, "not the string"),
        ({"active_joints": ["l_knee"]}, "unknown joints \\['l_knee'\\]"),
        ({"target_margin": 0.5}, "below 0.5"),
        ({"distractor": "dog"}, "unknown distractor mode 'dog'; valid modes: none, walk, chair, wave"),
        ({"render_mode": "human"}, "unknown render_mode 'human'"),
        ({"tool_hand": "middle"}, "middle"),
    ],
)
def test_bad_config_is_refused_before_a_model_is_built(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ReachEnv.default_config.configure(**kwargs)


def test_a_users_tool_on_a_body_task_tracks_its_tip():
    config = ReachEnv.default_config.configure(tool="rake")
    assert config.self_site == "tool_tip"
    assert ReachEnv.default_config.configure(tool="rake", self_site="l_elbow").self_site == "l_elbow"


@pytest.mark.parametrize("cls", [ReachEnv, RakeEnv, VacuumEnv])
def test_the_posture_is_the_tasks_keyframe(cls):
    env = cls()
    env.reset(seed=0)
    key = env.config.keyframe
    posture = env.physics.posture
    assert list(posture) == list(ROBOT_JOINTS)
    held = [j for j in ROBOT_JOINTS if j not in env.active_joints]
    q = {j: env.data.joint(j).qpos[0] for j in held}
    np.testing.assert_allclose([q[j] for j in held], [posture[j] for j in held], atol=2e-3, err_msg=key)
    if env.tool is None:  # no tool joints: the compiled keyframe is the posture
        np.testing.assert_array_equal(env.model.key(key).qpos[: len(ROBOT_JOINTS)], list(posture.values()))
    env.close()


def test_unknown_keyframe_names_the_valid_ones():
    from dije_gym.envs.physics import HumanoidPhysics

    with pytest.raises(
        ValueError, match="unknown keyframe 'sit'; valid: \\['home', 'reach', 'rake', 'vacuum'\\]"
    ):
        HumanoidPhysics("scene.xml", 32, 24, keyframe="sit")


def test_joint_target_is_the_servo_command():
    env = gym.make("DIJE/Reach-v0")
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["joint_target"], obs["joint_pos"], atol=1e-6)  # at rest at reset
    obs2, *_ = env.step(np.array([1.0, -1.0, 0.5, 0.0], np.float32))
    np.testing.assert_allclose(obs2["joint_target"] - obs["joint_target"], [0.05, -0.05, 0.025, 0], atol=1e-6)
    assert env.observation_space["joint_target"].contains(obs2["joint_target"])
    env.close()
