"""Ground truth against independent computations: finite differences, J dq, the previous
frame's own render, the projected motion of named sites, and the distractor's overlap."""

import cv2
import gymnasium as gym
import numpy as np
import pytest

from conftest import kinematic_derivative, rollout
from dije_gym import LABEL_BACKGROUND, LABEL_DISTRACTOR, LABEL_ROBOT, LABEL_TOOL


def project(model, data, cam_id, points):
    """Independent pinhole projection (docs/conventions.md) of world points (n, 3)."""
    pos, mat = data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3)
    pc = (points - pos) @ mat
    h, w = 240, 320
    f = (h / 2) / np.tan(np.deg2rad(model.cam_fovy[cam_id]) / 2)
    z = -pc[:, 2]
    return np.stack([w / 2 - 0.5 + f * pc[:, 0] / z, h / 2 - 0.5 - f * pc[:, 1] / z], axis=1)


def surface_points(env, gt, mask):
    """World points and body ids of the pixels in ``mask``, from depth (independent code)."""
    u = env.unwrapped
    cam = u.model.camera(u.camera_name).id
    v_idx, u_idx = np.nonzero(mask)
    f = 120 / np.tan(np.deg2rad(u.model.cam_fovy[cam]) / 2)
    z = gt.depth[mask].astype(np.float64)
    pc = np.stack([(u_idx - 159.5) * z / f, -(v_idx - 119.5) * z / f, -z], axis=1)
    pos, mat = u.data.cam_xpos[cam], u.data.cam_xmat[cam].reshape(3, 3)
    return pc @ mat.T + pos, gt.body_id[mask], cam


NECK_AND_ARMS = ["neck_y", "neck_p", "l_elbow_p", "r_shoulder_p"]


@pytest.fixture(params=[None, NECK_AND_ARMS], ids=["reach_joints", "neck_and_arms"])
def moved_env(make_reach, request):
    """After 20 frames of random motion; the second set moves the camera too."""
    env = make_reach(distractor="walk", active_joints=request.param)
    rollout(env, seed=4, steps=20)
    return env


@pytest.fixture(
    params=[None, NECK_AND_ARMS, "Rake", "Vacuum"], ids=["reach_joints", "neck_and_arms", "rake", "vacuum"]
)
def moved_any_env(make_reach, request):
    """Reach with either joint set, and the tool tasks (whose tool pixels carry J too)."""
    if request.param in ("Rake", "Vacuum"):
        env = gym.make(f"DIJE/{request.param}-v0", distractor="walk")
        request.addfinalizer(env.close)
    else:
        env = make_reach(distractor="walk", active_joints=request.param)
    rollout(env, seed=4, steps=20)
    return env


def test_labels_depth_and_shapes(moved_env):
    gt = moved_env.unwrapped.ground_truth()
    assert gt.depth.shape == (240, 320) and gt.depth.dtype == np.float32
    assert gt.labels.dtype == np.uint8 and gt.body_id.dtype == np.int32
    assert gt.jacobian.shape == (240, 320, 2, 4) and gt.jacobian.dtype == np.float32
    assert gt.flow.shape == (240, 320, 2) and gt.flow_valid.dtype == bool
    labels = set(np.unique(gt.labels))
    assert {LABEL_BACKGROUND, LABEL_ROBOT, LABEL_DISTRACTOR} <= labels
    robot = gt.labels == LABEL_ROBOT
    assert np.all(np.linalg.norm(gt.jacobian[~robot], axis=(-2, -1)) == 0)
    assert 0.1 < gt.depth[robot].min() and gt.depth[robot].max() < 1.5
    names = {moved_env.unwrapped.model.body(b).name for b in np.unique(gt.body_id[robot])}
    assert "l_upper_arm" in names or "l_forearm_link" in names


def test_dense_jacobian_matches_finite_differences(moved_any_env):
    """The tree Jacobian of every robot and tool pixel (passive joints held, docs/conventions.md)."""
    u = moved_any_env.unwrapped
    gt = u.ground_truth()
    robot = (gt.labels == LABEL_ROBOT) | (gt.labels == LABEL_TOOL)
    points, bodies, cam = surface_points(moved_any_env, gt, robot)
    keep = np.random.default_rng(0).choice(len(points), size=min(2000, len(points)), replace=False)
    points, bodies = points[keep], bodies[keep]
    xpos, xmat = u.data.xpos[bodies], u.data.xmat[bodies].reshape(-1, 3, 3)
    local = np.einsum("nji,nj->ni", xmat, points - xpos)

    def pixels(data):
        moved = np.einsum("nij,nj->ni", data.xmat[bodies].reshape(-1, 3, 3), local)
        return project(u.model, data, cam, moved + data.xpos[bodies])

    fd = kinematic_derivative(moved_any_env, pixels, eps=1e-5)  # (n, 2, Nj)
    est = gt.jacobian[robot][keep]
    moving = np.linalg.norm(fd, axis=(1, 2)) > 1.0  # px/rad: pixels the active joints move
    rel = np.linalg.norm(est - fd, axis=(1, 2))[moving] / np.linalg.norm(fd, axis=(1, 2))[moving]
    assert moving.sum() > 300
    assert np.median(rel) <= 0.01, np.median(rel)
    assert np.percentile(rel, 90) <= 0.02


@pytest.mark.parametrize("joints", [None, NECK_AND_ARMS], ids=["reach_joints", "neck_and_arms"])
def test_flow_is_j_times_the_joint_displacement_for_small_motions(make_reach, joints):
    env = make_reach(distractor="none", active_joints=joints)
    env.reset(seed=2)
    u = env.unwrapped
    obs, *_ = env.step(np.array([0.2, -0.2, 0.2, 0.2], np.float32))  # a few px of flow
    gt = u.ground_truth()
    dq = obs["joint_delta"].astype(np.float64)
    mask = (gt.labels == LABEL_ROBOT) & gt.flow_valid
    predicted = gt.jacobian[mask] @ dq
    flow = gt.flow[mask]
    moving = np.linalg.norm(predicted, axis=1) > 0.5
    rel = np.linalg.norm(flow - predicted, axis=1)[moving] / np.linalg.norm(predicted, axis=1)[moving]
    assert moving.sum() > 1000
    assert np.median(rel) < 0.05, np.median(rel)


def test_flow_points_back_to_the_same_body_point_in_the_previous_render(moved_any_env):
    """x - flow, looked up in the previous frame's depth, is the same body-fixed point."""
    u = moved_any_env.unwrapped
    prev_depth, prev_body = u.physics.render_depth_segmentation(u.previous_poses)
    gt = u.ground_truth()
    cam = u.model.camera(u.camera_name).id
    mask = gt.flow_valid & (gt.labels != LABEL_BACKGROUND)
    v_idx, u_idx = np.nonzero(mask)
    src_u, src_v = u_idx - gt.flow[mask][:, 0], v_idx - gt.flow[mask][:, 1]
    z_prev = cv2.remap(
        prev_depth, src_u.astype(np.float32)[None], src_v.astype(np.float32)[None], cv2.INTER_NEAREST
    )[0].astype(np.float64)
    f = 120 / np.tan(np.deg2rad(u.model.cam_fovy[cam]) / 2)
    pc = np.stack([(src_u - 159.5) * z_prev / f, -(src_v - 119.5) * z_prev / f, -z_prev], axis=1)
    poses = u.previous_poses
    p_prev = pc @ poses.cam_xmat[cam].reshape(3, 3).T + poses.cam_xpos[cam]
    bodies = gt.body_id[mask]
    local_prev = np.einsum("nji,nj->ni", poses.xmat[bodies].reshape(-1, 3, 3), p_prev - poses.xpos[bodies])
    points, _, _ = surface_points(moved_any_env, gt, mask)
    local_now = np.einsum("nji,nj->ni", u.data.xmat[bodies].reshape(-1, 3, 3), points - u.data.xpos[bodies])
    err = np.linalg.norm(local_prev - local_now, axis=1)
    moving = np.linalg.norm(gt.flow[mask], axis=1) > 0.5
    assert moving.sum() > 500
    assert np.median(err[moving]) < 0.005  # m: within a pixel's footprint


def test_flow_matches_the_projected_motion_of_named_sites(make_reach):
    env = make_reach(distractor="none")
    env.reset(seed=1)
    u = env.unwrapped
    errors = []
    for _ in range(15):
        before = {s: u.project_site(s) for s in ("l_wrist", "l_elbow")}
        env.step(np.array([0.5, 0.5, 0.0, -0.5], np.float32))
        gt = u.ground_truth()
        for site in before:
            after = u.project_site(site)
            col, row = np.rint(after).astype(int)
            if not (0 <= col < 320 and 0 <= row < 240) or not gt.flow_valid[row, col]:
                continue
            motion = after - before[site]
            assert gt.labels[row, col] == LABEL_ROBOT
            errors.append(np.linalg.norm(gt.flow[row, col] - motion) / max(np.linalg.norm(motion), 1.0))
    assert len(errors) >= 15
    # The visible surface lies a joint sphere's radius (3-4.5 cm) off the site: 15 % slack.
    assert np.median(errors) < 0.15, np.median(errors)


def test_the_self_point_moves_with_the_surface_the_camera_sees_there(make_reach):
    """p_self is the visible surface point at the site's pixel (what a click marks), so its
    motion is the flow there, far closer than the 15 % of the site inside the limb."""
    env = make_reach(distractor="none")
    _, info = env.reset(seed=1)
    u = env.unwrapped
    errors = []
    for _ in range(15):
        before = info["p_self"]
        _, _, _, _, info = env.step(np.array([0.5, 0.5, 0.3, -0.5], np.float32))
        gt = u.ground_truth()
        col, row = np.rint(info["p_self"]).astype(int)
        motion = info["p_self"] - before
        if gt.flow_valid[row, col] and np.linalg.norm(motion) > 1.0:
            assert gt.labels[row, col] == LABEL_ROBOT
            errors.append(np.linalg.norm(gt.flow[row, col] - motion) / np.linalg.norm(motion))
    assert len(errors) >= 10
    assert np.median(errors) < 0.03, np.median(errors)


@pytest.mark.parametrize(
    "task, joints, largest",
    [("Reach", ["l_shoulder_p", "l_elbow_p", "neck_y"], 50.0), ("Rake", None, 10.0)],
)
def test_self_point_jacobian_matches_finite_differences(task, joints, largest):
    """The tree Jacobian of the tracked point: on the rake (a closed chain) the passive pivot
    and slide are held, so only r_elbow_p has a column (the left arm's are 0)."""
    kwargs = {} if joints is None else {"active_joints": joints}
    env = gym.make(f"DIJE/{task}-v0", **kwargs)
    rollout(env, seed=2, steps=5)
    u = env.unwrapped
    J = u.self_point_jacobian()
    numeric = kinematic_derivative(env, u.self_point_pixel)
    np.testing.assert_allclose(J, numeric, rtol=1e-4, atol=1e-3)
    assert np.abs(J).max() > largest
    if task == "Rake":
        np.testing.assert_allclose(J[:, :2], 0.0, atol=1e-9)
    env.close()


def test_occlusion_and_static_world(make_reach):
    """Carried independently to the previous frame, a person pixel that the robot covered
    then is never valid; valid pixels saw the same body there; the static world has no flow."""
    env = make_reach(distractor="walk")
    env.reset(seed=0)
    u = env.unwrapped
    rng = np.random.default_rng(0)
    occluded_total = 0
    for _ in range(90):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        prev_depth, prev_body = u.physics.render_depth_segmentation(u.previous_poses)
        gt = u.ground_truth()
        person = gt.labels == LABEL_DISTRACTOR
        points, bodies, cam = surface_points(env, gt, person)
        local = np.einsum("nji,nj->ni", u.data.xmat[bodies].reshape(-1, 3, 3), points - u.data.xpos[bodies])
        poses = u.previous_poses
        back = np.einsum("nij,nj->ni", poses.xmat[bodies].reshape(-1, 3, 3), local) + poses.xpos[bodies]
        uv = project(u.model, poses, cam, back)
        col, row = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (col >= 0) & (col < 320) & (row >= 0) & (row < 240)
        seen = np.full(len(bodies), -1)
        seen[inside] = prev_body[row[inside], col[inside]]
        occluded = inside & (u.physics.body_labels[np.maximum(seen, 0)] == LABEL_ROBOT)
        valid = gt.flow_valid[person]
        occluded_total += occluded.sum()
        assert not (valid & occluded).any()
        assert np.all(seen[valid] == bodies[valid])
        world = gt.body_id == 0
        assert np.all(gt.flow[world] == 0)
        # a static world pixel is valid exactly when the previous frame saw the world there
        np.testing.assert_array_equal(gt.flow_valid[world], prev_body[world] == 0)
    assert occluded_total > 100  # the arm did pass in front of the person


def test_walking_person_overlaps_the_moving_arm_in_30_percent_of_frames(make_reach):
    env = make_reach(distractor="walk")
    kernel = np.ones((7, 7), np.uint8)
    for seed in (0, 1):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        overlap = 0
        n = 600
        for _ in range(n):
            env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            gt = env.unwrapped.ground_truth()
            moving_arm = (gt.labels == LABEL_ROBOT) & (np.linalg.norm(gt.jacobian, axis=(-2, -1)) > 0)
            near_arm = cv2.dilate(moving_arm.astype(np.uint8), kernel).astype(bool)
            overlap += bool((near_arm & (gt.labels == LABEL_DISTRACTOR)).any())
        assert overlap / n >= 0.3, (seed, overlap / n)


def test_ground_truth_every_frame_equals_ground_truth_on_demand(make_reach):
    """Reusing the previous frame's render (when asked every frame) changes no bit."""
    every, once = make_reach(distractor="walk"), make_reach(distractor="walk")
    rng = np.random.default_rng(0)
    every.reset(seed=9)
    once.reset(seed=9)
    for _ in range(12):
        action = rng.uniform(-1, 1, 4).astype(np.float32)
        every.step(action)
        once.step(action)
        a = every.unwrapped.ground_truth()
    b = once.unwrapped.ground_truth()
    for field in ("depth", "labels", "body_id", "jacobian", "flow", "flow_valid"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
