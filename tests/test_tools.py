"""Tools: a user's tool file attached to a hand (errors included), and DIJE/Vacuum-v0."""

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dije_gym  # noqa: F401
from conftest import rollout
from dije_gym import LABEL_TOOL

# A hook the project does not ship: its grip frame is turned and off the body's origin, and
# its tip sits on a second, nested body. The shaft runs along +z of the grip: out of the fist.
HOOK = """
<mujoco model="hook">
  <compiler angle="degree"/>
  <worldbody>
    <body name="hook" pos="1 2 3" euler="10 20 30">
      <geom type="capsule" size="0.012" fromto="0 0 -0.02 0 0 0.2" rgba="0.9 0.5 0.1 1"
            contype="0" conaffinity="0"/>
      <site name="grip" pos="0 0 -0.01" euler="0 0 90"/>
      <body name="bend" pos="0 0 0.2" euler="0 60 0">
        <geom type="capsule" size="0.012" fromto="0 0 0 0 0 0.12" contype="0" conaffinity="0"/>
        <site name="tip" pos="0 0 0.12"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def write(tmp_path, text, name="tool.xml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("hand", ["left", "right"])
def test_a_user_tool_is_held_at_the_grip_and_its_tip_is_the_self_point(tmp_path, hand):
    # Reach's camera looks at the left arm: a right-hand tool is in view only where the right
    # arm moves it there, so it drives the right arm.
    joints = ["r_shoulder_p", "r_shoulder_r", "r_shoulder_y", "r_elbow_p"] if hand == "right" else None
    env = gym.make("DIJE/Reach-v0", tool=write(tmp_path, HOOK), tool_hand=hand, active_joints=joints)
    u = env.unwrapped
    obs, info = env.reset(seed=0)
    assert info["self_in_view"]
    assert info["self_site"] == "tool_tip"
    side = hand[0]
    np.testing.assert_allclose(u.data.site("tool_grip").xpos, u.data.site(f"{side}_grip").xpos, atol=1e-9)
    np.testing.assert_allclose(u.data.site("tool_grip").xmat, u.data.site(f"{side}_grip").xmat, atol=1e-9)
    tip_body = u.model.body(u.model.site("tool_tip").bodyid[0])
    assert tip_body.name == "tool_bend" and u.model.body(tip_body.parentid[0]).name == "tool_hook"
    assert u.model.body(u.model.body("tool_hook").parentid[0]).name == f"{side}_hand"
    env.close()


def test_a_user_tool_moves_with_the_hand_and_is_labelled_tool(tmp_path):
    env = gym.make("DIJE/Reach-v0", tool=write(tmp_path, HOOK))
    u = env.unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    rollout(env, seed=1, steps=5)
    gt = u.ground_truth()
    tool = gt.labels == LABEL_TOOL
    assert tool.sum() > 20
    # The tool rides on the left hand: the active (left arm) joints move its pixels.
    assert np.median(np.linalg.norm(gt.jacobian[tool], axis=(-2, -1))) > 10
    # The tip site is where the self point is when it is in view.
    assert np.linalg.norm(u.self_point_pixel() - u.project_site("tool_tip")) < 15
    env.close()


@pytest.mark.parametrize(
    "text, match",
    [
        (HOOK.replace('name="grip"', 'name="handle"'), r"lacks the site\(s\) \['grip'\]"),
        (HOOK.replace('name="tip"', 'name="end"'), r"lacks the site\(s\) \['tip'\]"),
        (
            HOOK.replace("<worldbody>", '<worldbody><body name="extra"><geom size="0.01"/></body>'),
            "exactly one body",
        ),
        (
            HOOK.replace('<site name="grip" pos="0 0 -0.01" euler="0 0 90"/>', "").replace(
                '<site name="tip"', '<site name="grip"/><site name="tip"'
            ),
            "must be on the tool's body",
        ),
        ("<mujoco><worldbody><body></mujoco>", "not valid MJCF"),
        (
            HOOK.replace('euler="10 20 30">', 'euler="10 20 30"><freejoint name="loose"/>'),
            r"free joint\(s\) \['loose'\]",
        ),
        (
            HOOK.replace(
                '<body name="bend" pos="0 0 0.2" euler="0 60 0">',
                '<body name="bend" pos="0 0 0.2" euler="0 60 0"><joint name="knuckle"/>',
            ).replace("</worldbody>", '</worldbody><actuator><position joint="knuckle" kp="1"/></actuator>'),
            r"actuator\(s\) \['actuator 0 \(unnamed\)'\]: a tool's joints are passive",
        ),
    ],
)
def test_bad_tool_files_raise(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        gym.make("DIJE/Reach-v0", tool=write(tmp_path, text))


def test_missing_tool_file_and_unknown_hand_raise(tmp_path):
    with pytest.raises(ValueError, match="not found; give a path to an MJCF file or one of"):
        gym.make("DIJE/Reach-v0", tool=str(tmp_path / "nope.xml"))
    with pytest.raises(ValueError, match="unknown tool_hand 'middle'; valid: left, right"):
        gym.make("DIJE/Reach-v0", tool=write(tmp_path, HOOK), tool_hand="middle")
    with pytest.raises(ValueError, match="is a folder; give the path of an MJCF file in it"):
        gym.make("DIJE/Reach-v0", tool=str(tmp_path))


def test_a_tool_that_collides_with_the_robot_at_reset_raises(tmp_path):
    # A ball round the hand, big enough to take in the forearm and the head.
    bar = HOOK.replace(
        '<geom type="capsule" size="0.012" fromto="0 0 -0.02 0 0 0.2" rgba="0.9 0.5 0.1 1"\n'
        '            contype="0" conaffinity="0"/>',
        '<geom name="ball" type="sphere" size="0.5"/>',
    )
    with pytest.raises(
        ValueError, match="collides with the robot in the task posture: tool geom 'ball' touches"
    ):
        gym.make("DIJE/Reach-v0", tool=write(tmp_path, bar))


TOOL_TASKS = {
    "Vacuum": ("l_shoulder_p", "l_elbow_p", "l_wrist_p"),
    "Rake": ("l_shoulder_p", "l_elbow_p", "r_elbow_p"),
}


@pytest.fixture(params=list(TOOL_TASKS))
def tool_task(request):
    env = gym.make(f"DIJE/{request.param}-v0", distractor="walk")
    yield request.param, env
    env.close()


@pytest.fixture
def vacuum():
    env = gym.make("DIJE/Vacuum-v0", distractor="walk")
    yield env
    env.close()


@pytest.fixture
def rake():
    env = gym.make("DIJE/Rake-v0", distractor="walk")
    yield env
    env.close()


def test_tool_task_passes_check_env_with_the_tool_tip_in_view(tool_task):
    name, env = tool_task
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    u = env.unwrapped
    obs, info = env.reset(seed=0)
    assert u.active_joints == TOOL_TASKS[name]
    assert info["self_site"] == "tool_tip" and info["self_in_view"]
    assert (u.ground_truth().labels == LABEL_TOOL).sum() > 1000
    assert not u.physics.warnings()


def test_tool_task_same_seed_same_bits(tool_task):
    _, env = tool_task
    a = rollout(env, seed=3, steps=8)
    b = rollout(env, seed=3, steps=8)
    for x, y in zip(a, b, strict=True):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])


@pytest.mark.parametrize("action, match", [([np.nan, 0, 0], "NaN or inf"), ([0, 0], "shape")])
def test_tool_task_bad_actions_raise(tool_task, action, match):
    _, env = tool_task
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(np.array(action, np.float32))


def test_tool_task_motion_jacobian_predicts_the_tips_motion_and_the_tree_jacobian_does_not(tool_task):
    """Passive joints move with the active ones (the vacuum's swivel and wheels, the rake's
    pivot and sleeve): the measured J explains the tip's motion, the tree J does not."""
    name, env = tool_task
    u = env.unwrapped
    env.reset(seed=1)
    J_motion, J_tree = u.motion_jacobian(), u.self_point_jacobian()
    before, q_before = u.self_point_pixel(), u.data.qpos[u.physics.qpos_index(u.active_joints)].copy()
    for _ in range(6):
        env.step(np.array([1.0, 0.0, 0.0], np.float32))
    for _ in range(6):
        env.step(np.zeros(3, np.float32))
    moved = u.self_point_pixel() - before
    dq = u.data.qpos[u.physics.qpos_index(u.active_joints)] - q_before
    assert np.linalg.norm(moved) > 2
    assert np.linalg.norm(J_motion @ dq - moved) < 0.3 * np.linalg.norm(moved)
    assert np.linalg.norm(J_tree @ dq - moved) > 0.5 * np.linalg.norm(moved)


@pytest.mark.parametrize("name, seed", [("Vacuum", 2), ("Rake", 1)])
def test_tool_task_oracle_reaches_its_target(name, seed):
    from dije_gym.baselines import OracleServo

    env = dije_gym.DIJEWrapper(gym.make(f"DIJE/{name}-v0"), flow="gt")
    obs, info = env.reset(seed=seed)
    policy = OracleServo(env)
    policy.reset()
    for _ in range(200):
        obs, _, _, _, info = env.step(policy.act(obs))
        if info["success"]:
            break
    assert info["success"], info["distance_px"]
    env.close()


def test_the_vacuum_rides_on_its_wheels(vacuum):
    u = vacuum.unwrapped
    vacuum.reset(seed=0)
    wheels = [u.model.geom(f"tool_wheel_{w}").id for w in ("fl", "fr", "rl", "rr")]
    floor = u.model.geom("floor").id
    on_floor = {c.geom1 if c.geom2 == floor else c.geom2 for c in u.data.contact[: u.data.ncon]}
    assert on_floor and on_floor <= set(wheels)


def test_vacuum_targets_lie_on_the_line_the_head_rolls_on(vacuum):
    u = vacuum.unwrapped
    for seed in range(4):
        obs, info = vacuum.reset(seed=seed)
        head = u.model.site("tool_tip").bodyid[0]
        forward = u.data.xmat[head].reshape(3, 3)[:, 0]
        # The line's image: the projections of points along the forward axis.
        line = np.array(
            [
                u.camera.project_world(u.self_point_world() + t * forward * [1, 1, 0], u.data)[0]
                for t in (-0.25, 0.12)
            ]
        )
        d = line[1] - line[0]
        offset = obs["target"] - line[0]
        distance_to_line = abs(d[0] * offset[1] - d[1] * offset[0]) / np.linalg.norm(d)
        assert distance_to_line < 1.0


def test_vacuum_targets_keep_the_least_distance_from_the_head():
    near = {0.0: 0, 0.075: 0}
    for least in near:
        env = gym.make("DIJE/Vacuum-v0", distractor="none", min_target_distance=least)
        for seed in range(6):
            _, info = env.reset(seed=seed)
            near[least] += info["distance_px"] < 0.075 * 320
        env.close()
    assert near[0.075] == 0 and near[0.0] > 0, near


def test_vacuum_falls_back_to_a_reachable_target_where_no_line_crosses_the_margin(vacuum, monkeypatch):
    """A head rolled off its lines must not end the episode: the joint-space target of the
    other tasks, inside the margin (it raised RuntimeError before)."""
    import dije_gym.envs.vacuum as vacuum_module

    monkeypatch.setattr(vacuum_module, "line_target", lambda *args: None)
    obs, info = vacuum.reset(seed=0)
    u = vacuum.unwrapped
    assert u._in_margin(obs["target"]) and np.all(np.isfinite(obs["target"]))
    assert info["distance_px"] > 0


def test_the_vacuum_head_rolls_forwards_and_resists_sideways():
    from dije_gym.baselines.bench.vacuum import measure_resistance

    r = measure_resistance(force=2.0)
    assert r["forward_speed"] > 0.01  # m/s under 2 N: it rolls (0.025 measured)
    assert r["ratio"] > 10


def test_the_rake_is_held_in_both_hands_and_the_left_hand_slides(rake):
    """The closed chain: the left grip stays on the shaft while the left arm alone moves the
    rake's head (along the tree it moves nothing of the rake: test_ground_truth) and slides
    along the shaft."""
    u = rake.unwrapped
    rake.reset(seed=0)
    slide = u.model.joint("tool_slide").qposadr[0]
    s0, tip0 = u.data.qpos[slide], u.self_point_pixel()
    for _ in range(25):
        rake.step(np.array([0.0, 1.0, 0.0], np.float32))  # l_elbow_p only
        gap = np.linalg.norm(u.data.site("tool_hold").xpos - u.data.site("l_grip").xpos)
        assert gap < 3e-3
    assert abs(u.data.qpos[slide] - s0) > 5e-3  # m along the shaft
    assert np.linalg.norm(u.self_point_pixel() - tip0) > 5  # px


def test_the_rake_task_needs_a_hold_site_on_the_tool(tmp_path):
    with pytest.raises(ValueError, match="has no 'hold' site"):
        gym.make("DIJE/Rake-v0", tool=write(tmp_path, HOOK))


# A straight stick with a blade, along +z of its grip: out of the fist, the tool frame's
# approach direction. No material: it gets the project's texture.
STICK = """
<mujoco model="stick"><worldbody><body name="stick">
  <site name="grip"/>
  <geom name="rod" type="capsule" size="0.012" fromto="0 0 0.02 0 0 0.5" density="300"/>
  <geom name="blade" type="box" size="0.06 0.01 0.04" pos="0 0 0.52"/>
  <site name="tip" pos="0 0 0.56"/>
</body></worldbody></mujoco>
"""


@pytest.mark.parametrize("side", ["l", "r"])
def test_the_attachment_frame_points_z_out_of_the_fist_and_x_to_the_thumb(side):
    env = gym.make("DIJE/Reach-v0")
    env.reset(seed=0)
    data = env.unwrapped.data
    grip = data.site(f"{side}_grip")
    axes = grip.xmat.reshape(3, 3)  # columns: the frame's x, y, z in world coordinates
    out_of_fist = data.geom(f"{side}_fingers_visual").xpos - data.site(f"{side}_hand").xpos
    assert axes[:, 2] @ out_of_fist / np.linalg.norm(out_of_fist) > 0.99
    assert axes[:, 2] @ (grip.xpos - data.site(f"{side}_wrist").xpos) > 0  # away from the forearm
    thumb = data.geom(f"{side}_thumb_visual").xpos - grip.xpos
    assert axes[:, 0] @ thumb > 0.03  # m: the thumb lies on +x
    env.close()


def test_a_stick_out_of_the_fist_is_held_textured_with_its_tip_in_view(tmp_path):
    env = gym.make("DIJE/Reach-v0", tool=write(tmp_path, STICK))
    u = env.unwrapped
    _, info = env.reset(seed=0)
    assert info["self_site"] == "tool_tip" and info["self_in_view"]
    margin = u.config.target_margin
    assert margin * u.width <= info["p_self"][0] <= (1 - margin) * u.width
    # The keyframe put the tip above the image: the arm starts in a nearer posture that shows
    # it (the reset noise is at most reset_noise_scale = 0.05 rad).
    keyframe = np.array([u.physics.posture[j] for j in u.active_joints])
    assert np.abs(env.reset(seed=0)[0]["joint_pos"] - keyframe).max() > 0.06
    tool_geoms = [g for g in range(u.model.ngeom) if u.model.geom(g).name.startswith("tool_")]
    names = {u.model.material(u.model.geom_matid[g]).name for g in tool_geoms}
    assert names == {"tool_dije_surface"}
    flat = gym.make("DIJE/Reach-v0", tool=write(tmp_path, STICK), tool_texture=False).unwrapped
    assert all(flat.model.geom_matid[g] == -1 for g in tool_geoms)
    env.close()
    flat.close()


def test_a_tool_no_posture_can_show_raises(tmp_path):
    with pytest.raises(ValueError, match="not in view inside a 10% image margin in the task posture, nor"):
        gym.make("DIJE/Reach-v0", tool=write(tmp_path, STICK), active_joints=["l_wrist_r"])
    # the left arm cannot show the right hand: the message names the right arm's joints
    right_arm = r"\['r_shoulder_p', 'r_shoulder_r', 'r_shoulder_y', 'r_elbow_p'\]"
    with pytest.raises(ValueError, match=f"none of the active joints .* moves that arm; .*{right_arm}"):
        gym.make("DIJE/Reach-v0", tool=write(tmp_path, STICK), tool_hand="right")


def test_the_collision_message_says_which_way_to_move(tmp_path):
    # The stick turned back along -z, through the forearm, and collidable.
    back = STICK.replace('fromto="0 0 0.02 0 0 0.5"', 'fromto="0 0 -0.02 0 0 -0.3"')
    with pytest.raises(
        ValueError, match=r"tool geom 'rod' touches robot geom '\w+': move it along \+z"
    ) as err:
        gym.make("DIJE/Reach-v0", tool=write(tmp_path, back))
    pairs = re.findall(r"tool geom '\w+' touches robot geom '\w+'", str(err.value))
    assert len(pairs) == len(set(pairs))  # each pair once, however many points it touches at


def test_motion_jacobian_rejects_bad_arguments(vacuum):
    vacuum.reset(seed=0)
    for kwargs, match in [
        ({"delta": 0}, "delta must be a finite, nonzero"),
        ({"delta": np.nan}, "delta"),
        ({"frames": 0}, "frames must be a positive int"),
    ]:
        with pytest.raises(ValueError, match=match):
            vacuum.unwrapped.motion_jacobian(**kwargs)
