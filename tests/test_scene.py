"""The scene: textured surfaces for optical flow, and the distractor person's motion modes."""

import cv2
import numpy as np

from dije_gym import LABEL_BACKGROUND, LABEL_DISTRACTOR, LABEL_ROBOT


def high_pass_std(image, mask):
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    detail = gray - cv2.GaussianBlur(gray, (0, 0), 2)
    inner = cv2.erode(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    assert inner.sum() > 100
    return float(detail[inner].std())


def test_robot_person_floor_and_wall_are_textured(make_reach):
    """Dense flow needs texture inside a limb: detail must be there, and come from the textures."""
    env = make_reach(distractor="wave")  # the person stands close: its shirt fills a region
    env.reset(seed=0)
    for _ in range(20):
        obs, *_ = env.step(np.zeros(4, np.float32))
    u = env.unwrapped
    gt = u.ground_truth()
    world = gt.body_id == 0
    rows = np.arange(gt.depth.shape[0])[:, None]
    regions = {
        "robot": gt.labels == LABEL_ROBOT,
        "person": gt.body_id == u.model.body("person_torso").id,
        "wall": world & (rows < 40),  # the reach view shows the walls above the floor
        "floor": world & (rows > 180),
    }
    textured = {name: high_pass_std(obs["image"], mask) for name, mask in regions.items()}
    u.model.geom_matid[:] = -1  # the same frame in one flat colour
    u.model.geom_rgba[:] = (0.6, 0.6, 0.6, 1.0)
    flat_image = u.physics.render_rgb()
    flat = {name: high_pass_std(flat_image, mask) for name, mask in regions.items()}
    for name in regions:
        assert textured[name] > 3.0, (name, textured[name])
        assert textured[name] > 1.5 * flat[name], (name, textured[name], flat[name])


def test_distractor_motion_does_not_depend_on_the_robot(make_reach):
    def person_track(action_scale):
        env = make_reach(distractor="walk")
        env.reset(seed=7)
        rng = np.random.default_rng(0)
        track = []
        for _ in range(60):
            env.step(action_scale * rng.uniform(-1, 1, 4).astype(np.float32))
            data = env.unwrapped.data
            track.append(np.concatenate([data.mocap_pos.ravel(), data.qpos[16:]]))
        return np.array(track)

    still, moving = person_track(0.0), person_track(1.0)
    np.testing.assert_array_equal(still, moving)
    assert np.ptp(still[:, 0]) > 0.3 or np.ptp(still[:, 1]) > 0.3  # it walks


def _episode(env, seed, frames):
    env.reset(seed=seed)
    for _ in range(frames):
        env.step(np.zeros(4, np.float32))
        yield env.unwrapped.ground_truth(), env.unwrapped.data


def test_none_keeps_the_person_out_of_view(make_reach):
    env = make_reach(distractor="none")
    for gt, _ in _episode(env, 0, 10):
        assert not (gt.labels == LABEL_DISTRACTOR).any()


def test_chair_person_is_seated_in_view_and_sways(make_reach):
    env = make_reach(distractor="chair")
    person = env.unwrapped.model.body("person").mocapid[0]
    in_view, moving = 0, 0
    for gt, data in _episode(env, 3, 90):
        assert data.mocap_pos[person, 2] < 0.6  # pelvis at seat height
        mask = (gt.labels == LABEL_DISTRACTOR) & gt.flow_valid
        in_view += mask.sum() > 500
        moving += mask.any() and np.median(np.linalg.norm(gt.flow[mask], axis=1)) > 0.05
    assert in_view == 90 and moving >= 80


def test_wave_hand_moves_close_to_the_robot_arm(make_reach):
    env = make_reach(distractor="wave")
    model = env.unwrapped.model
    hand_bodies = [model.body(b).id for b in ("person_r_forearm",)]
    close = 0
    for gt, _ in _episode(env, 0, 60):
        hand = np.isin(gt.body_id, hand_bodies)
        robot = (gt.labels == LABEL_ROBOT).astype(np.uint8)
        if hand.any():
            distance = cv2.distanceTransform(1 - robot, cv2.DIST_L2, 5)
            close += distance[hand].min() <= 15
    assert close >= 30


def test_background_label_is_the_static_world(make_reach):
    env = make_reach(distractor="none")
    env.reset(seed=0)
    gt = env.unwrapped.ground_truth()
    world = gt.body_id == 0
    assert world.mean() > 0.5
    assert np.all(gt.labels[world] == LABEL_BACKGROUND)
