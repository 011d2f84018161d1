"""SelfPointTracker on synthetic frames: the gate, the appearance anchor, the key's masks and
the point's own Jacobian, each against the motion it was built to follow."""

import cv2
import numpy as np
import pytest

from dije_gym.tracking import SelfPointTracker, _largest, _length, _square, sample


def _numpy_sample(field, point, scale):
    """The bilinear sample written in numpy, as ``sample`` was before its compiled kernel."""
    height, width = field.shape[:2]
    offset = 0.5 * (scale - 1)
    u = min(max((float(point[0]) - offset) / scale, 0.0), width - 1.0)
    v = min(max((float(point[1]) - offset) / scale, 0.0), height - 1.0)
    u0, v0 = min(int(u), max(width - 2, 0)), min(int(v), max(height - 2, 0))
    fu, fv = u - u0, v - v0
    u1, v1 = min(u0 + 1, width - 1), min(v0 + 1, height - 1)
    top = (1 - fu) * field[v0, u0].astype(np.float64) + fu * field[v0, u1]
    bottom = (1 - fu) * field[v1, u0].astype(np.float64) + fu * field[v1, u1]
    return (1 - fv) * top + fv * bottom


def test_the_trackers_2_vector_arithmetic_gives_numpys_bits():
    """``_square``, ``_length`` and ``_largest`` stand in for numpy's calls on the tracker's
    2-vectors and joint rows: the same values to the bit, over magnitudes from 1e-6 to 1e6."""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        vector = rng.standard_normal(2) * 10 ** rng.uniform(-6, 6)
        joints = rng.standard_normal(4) * 10 ** rng.uniform(-6, 2)
        assert _square(vector) == float(np.sum(vector**2))
        assert _length(vector) == float(np.linalg.norm(vector))
        assert _largest(joints) == float(np.max(np.abs(joints)))


@pytest.mark.parametrize("shape", [(12, 16, 2, 4), (12, 16, 2), (12, 16), (1, 16, 3), (12, 1)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int16])
@pytest.mark.parametrize("scale", [1, 2])
def test_sample_gives_the_bits_of_the_numpy_bilinear_sample(shape, dtype, scale):
    rng = np.random.default_rng(3)
    field = (rng.standard_normal(shape) * 100).astype(dtype)
    # inside, on the borders and off the image (the nearest border's neighbourhood)
    points = [*rng.uniform(-4, 16 * scale + 4, (40, 2)), (0, 0), (16 * scale - 1, 12 * scale - 1)]
    for point in points:
        got = sample(field, np.array(point), scale)
        want = _numpy_sample(field, np.array(point), scale)
        assert got.dtype == np.float64 and got.shape == np.shape(want)
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("scale", [1, 2])
def test_the_compiled_measurement_iteration_gives_the_bits_of_one_sample_an_iteration(scale):
    """``flow_fixed_point``: s <- flow(p + s) as ``field_at`` samples it, iteration by
    iteration; it stops at the first iterate that is not finite."""
    from dije_gym._kernels import flow_fixed_point

    rng = np.random.default_rng(4)
    flow = (rng.standard_normal((12, 16, 2)) * 3).astype(np.float32)
    flow[9:, 12:] = np.nan
    for point in rng.uniform(-2, 16 * scale + 2, (30, 2)):
        s = rng.normal(0.0, 2.0, 2)
        want, finite = s.copy(), True
        for _ in range(5):
            want = sample(flow, point + want, scale) * float(scale)
            if not np.all(np.isfinite(want)):
                finite = False
                break
        *got, ok = flow_fixed_point(
            flow, float(point[0]), float(point[1]), float(s[0]), float(s[1]), scale, 5
        )
        assert ok == finite
        if finite:
            np.testing.assert_array_equal(got, want)


def test_tracker_rejects_flow_the_joints_do_not_explain():
    tracker = SelfPointTracker(64, 48)
    tracker.reset((30.0, 20.0))
    flow = np.zeros((48, 64, 2), np.float32)
    flow[..., 0] = 12.0  # everything moved 12 px right, but J dq predicts 2 px down, tightly
    point = tracker.update(flow, np.array([0.0, 2.0]), variance=0.01)
    assert not tracker.accepted
    np.testing.assert_allclose(point, (30.0, 22.0))
    tracker.reset((30.0, 20.0))
    point = tracker.update(flow, np.array([10.0, 0.0]), variance=4.0)  # close to the prediction
    assert tracker.accepted and abs(point[0] - 30.0 - 12.0) < 0.1
    with pytest.raises(ValueError, match="finite pixel"):
        tracker.reset((np.nan, 1.0))


def _shifted(texture, shift):
    m = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    return cv2.warpAffine(texture, m, (texture.shape[1], texture.shape[0]), flags=cv2.INTER_LINEAR)


def _track_a_texture_under_lagging_flow(tracker, seed, start, noise=0.0):
    """The tracker's final error after a texture moved 1 px a frame for 30 frames (with fresh
    pixel noise of ``noise`` grey levels each frame) while the flow said 0.9 px."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (80, 100)).astype(np.float32), (0, 0), 1.5)
    start = np.asarray(start, np.float64)
    tracker.reset(start, texture.astype(np.uint8))
    flow = np.zeros((80, 100, 2), np.float32)
    flow[..., 0] = 0.9
    for k in range(1, 31):
        image = _shifted(texture, (float(k), 0.0)) + (rng.normal(0.0, noise, texture.shape) if noise else 0.0)
        tracker.update(
            flow, np.array([0.9, 0.0]), variance=4.0, image=np.clip(image, 0, 255).astype(np.uint8)
        )
    return np.linalg.norm(tracker.point - (start + (30.0, 0.0)))


@pytest.mark.parametrize("key_radius, bound", [(0, None), (6, 0.3)])
def test_appearance_anchor_removes_the_drift_of_biased_flow(key_radius, bound):
    """A texture moving 1 px a frame, measured by a flow that says 0.9 px: integrating the flow
    alone falls 0.1 px a frame behind; the key-patch anchor holds the point on the texture."""
    error = _track_a_texture_under_lagging_flow(SelfPointTracker(100, 80, key_radius=key_radius), 0, (40, 40))
    if bound is None:
        assert error == pytest.approx(3.0, abs=0.05)
    else:
        assert error < bound, error


@pytest.mark.parametrize(
    "use_label, key_motion, bound",
    [(False, 0.0, None), (True, 0.0, 1.5), (False, 0.5, 1.5), (True, 0.5, 1.5)],
)
def test_a_masked_key_follows_a_thin_bar_over_a_static_background(use_label, key_motion, bound):
    """A 7 px bar moves 1 px a frame over a static textured floor; the flow says 0.8 px (the
    bias of flow on thin structures). A key that includes the floor re-keys as the floor
    slides under it and drifts with the flow; a key masked to the self label, or to the pixels
    that moved with the point (``key_motion``), stays on the bar."""
    rng = np.random.default_rng(1)
    height, width = 80, 120
    floor = cv2.GaussianBlur(rng.uniform(0, 255, (height, width)).astype(np.float32), (0, 0), 1.5)
    bar = cv2.GaussianBlur(rng.uniform(0, 255, (height, width)).astype(np.float32), (0, 0), 1.5)
    rows = slice(37, 44)

    def frame(shift):
        image, label = floor.copy(), np.zeros((height, width), np.uint8)
        image[rows] = _shifted(bar, (shift, 0.0))[rows]
        label[rows] = 1
        return image.astype(np.uint8), label

    tracker = SelfPointTracker(width, height, key_motion=key_motion)
    start = np.array([30.0, 40.0])
    image, label = frame(0.0)
    tracker.reset(start, image)
    flow = np.zeros((height, width, 2), np.float32)
    flow[rows, :, 0] = 0.8
    for k in range(1, 41):
        image, label = frame(float(k))
        tracker.update(flow, np.array([0.8, 0.0]), 4.0, image, label if use_label else None)
    error = np.linalg.norm(tracker.point - (start + (40.0, 0.0)))
    if bound is None:
        assert error > 3.0, error  # without the mask the key slides with the floor
    else:
        assert error < bound, error


@pytest.mark.parametrize("rekey_score, bound", [(0.9, None), (0.6, 1.5)])
def test_a_new_key_is_taken_where_the_old_one_matches(rekey_score, bound):
    """A texture moving 1 px a frame under fresh noise (its key correlates 0.6-0.9 from frame
    to frame), the flow saying 0.9 px: keys re-taken at the flow's estimate (rekey_score =
    key_score) keep its lag; keys re-taken at the old key's match do not."""
    tracker = SelfPointTracker(100, 80, rekey_score=rekey_score, key_motion=0.0)
    error = _track_a_texture_under_lagging_flow(tracker, 3, (30, 40), noise=10.0)
    if bound is None:
        assert error == pytest.approx(3.0, abs=0.05)
    else:
        assert error < bound, error


def test_the_anchor_moves_the_point_when_the_gate_rejects_right_flow():
    """J says the point stands still (a wrong prediction with a small variance), the texture
    and the flow move 1 px a frame: the gate rejects the flow, the key match still follows."""
    rng = np.random.default_rng(2)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (80, 100)).astype(np.float32), (0, 0), 1.5)
    tracker = SelfPointTracker(100, 80)
    start = np.array([40.0, 40.0])
    tracker.reset(start, texture.astype(np.uint8))
    flow = np.zeros((80, 100, 2), np.float32)
    flow[..., 0] = 1.0
    for k in range(1, 21):
        tracker.update(
            flow, np.zeros(2), variance=0.01, image=_shifted(texture, (float(k), 0.0)).astype(np.uint8)
        )
        assert not tracker.accepted
    assert np.linalg.norm(tracker.point - (start + (20.0, 0.0))) < 0.5


def _thin_bar_scene(seed: int, height: int = 80, width: int = 120):
    """A static 7 px textured bar (rows 37-43) over a textured background."""
    rng = np.random.default_rng(seed)
    background = cv2.GaussianBlur(rng.uniform(0, 255, (height, 3 * width)).astype(np.float32), (0, 0), 1.5)
    bar = cv2.GaussianBlur(rng.uniform(0, 255, (height, width)).astype(np.float32), (0, 0), 1.5)
    return background, bar, slice(37, 44)


@pytest.mark.parametrize("key_motion, bound", [(0.0, None), (0.5, 0.3)])
def test_a_person_passing_behind_a_still_tool_does_not_take_the_key(key_motion, bound):
    """The robot stands still (J dq = 0) with its point on a thin bar while a textured person
    walks 2 px a frame behind it. The flow at the point is 0 and accepted; the key stops
    matching because the background changed. A new key taken then is half person, matches the
    person's motion the next frame and drags the point along; the tracker takes no new key on
    a frame the point did not move."""
    background, bar, rows = _thin_bar_scene(4)
    height, width = bar.shape
    flow = np.zeros((height, width, 2), np.float32)
    flow[..., 0] = 2.0
    flow[rows] = 0.0

    def frame(k):
        image = background[:, 2 * k : 2 * k + width].copy()
        image[rows] = bar[rows]
        return image.astype(np.uint8)

    tracker = SelfPointTracker(width, height, key_motion=key_motion)
    start = np.array([60.0, 40.0])
    tracker.reset(start, frame(0))
    for k in range(1, 21):
        tracker.update(flow, np.zeros(2), 0.0, frame(k))
    error = np.linalg.norm(tracker.point - start)
    if bound is None:
        assert error > 3.0, error
    else:
        assert error < bound, error


@pytest.mark.parametrize("key_motion, accepted", [(0.0, True), (0.5, False)])
def test_flow_zeroed_where_the_joints_move_the_point_is_no_measurement(key_motion, accepted):
    """The still test zeroes DIS's flow where the frames barely change, which on a thin tool tip
    can happen while the tip moves: that zero says nothing of the point."""
    tracker = SelfPointTracker(64, 48, key_motion=key_motion)
    tracker.reset((30.0, 20.0))
    point = tracker.update(np.zeros((48, 64, 2), np.float32), np.array([0.0, 2.0]), variance=1.0)
    assert tracker.accepted is accepted
    if not accepted:
        np.testing.assert_allclose(point, (30.0, 22.0))
    tracker.reset((30.0, 20.0))
    tracker.update(np.zeros((48, 64, 2), np.float32), np.array([0.0, 0.3]), variance=1.0)
    assert tracker.accepted  # below key_motion: the point may have stood still


def _track_with_a_wrong_dense_jacobian(local_memory: float, seed: int = 5) -> tuple[float, int]:
    """The point moves J dq, with random joint motion for 40 frames (exploring), then along
    one direction for 10 (reaching). The dense J the tracker is given is another one, with a
    wide variance: what the estimator learns at a thin tool's tip where a person walks
    behind it. The flow is the point's while exploring, then the person's. How far the
    tracker's error grew over the person's frames, px, and how many of them it accepted."""
    rng = np.random.default_rng(seed)
    height, width, nj = 480, 640, 3
    J_true = rng.normal(0.0, 400.0, (2, nj))
    J_person = rng.normal(0.0, 400.0, (2, nj))
    dense = np.broadcast_to(J_person, (height, width, 2, nj))
    p = np.full((height, width, nj), 1e4)
    tracker = SelfPointTracker(width, height, local_memory=local_memory)
    truth = np.array([320.0, 240.0])
    tracker.reset(truth)
    flow = np.zeros((height, width, 2), np.float32)
    accepted = 0
    reach = rng.normal(0.0, 0.006, nj)
    for k in range(50):
        if k == 40:  # the person arrives
            before = float(np.linalg.norm(tracker.point - truth))
        dq = rng.normal(0.0, 0.006, nj) if k < 40 else reach
        s_true = J_true @ dq
        truth = truth + s_true
        flow[:] = s_true if k < 40 else J_person @ dq
        s_pred, variance = tracker.predict(dense, p, dq)
        tracker.update(flow, s_pred, variance)
        accepted += k >= 40 and tracker.accepted
    return float(np.linalg.norm(tracker.point - truth)) - before, accepted


@pytest.mark.parametrize("seed", [5, 6])
def test_the_points_own_jacobian_keeps_a_person_from_capturing_it(seed):
    dense_growth, dense_accepted = _track_with_a_wrong_dense_jacobian(0, seed)
    assert dense_accepted == 10 and dense_growth > 20.0  # it followed the person
    own_growth, own_accepted = _track_with_a_wrong_dense_jacobian(30.0, seed)
    assert own_accepted == 0 and own_growth < 0.25 * dense_growth, (own_growth, own_accepted)


def test_the_points_own_jacobian_is_learnt_from_its_track():
    """Flow that is the point's motion: the tracker's own J converges to the true one, and J_self
    (``jacobian``, with ``fuse_jacobian``) reports it where the dense J is uninformative."""
    rng = np.random.default_rng(6)
    J_true = rng.normal(0.0, 100.0, (2, 4))
    tracker = SelfPointTracker(80, 60, fuse_jacobian=True)
    tracker.reset((40.0, 30.0))
    flow = np.zeros((60, 80, 2), np.float32)
    J0, p0 = np.zeros((60, 80, 2, 4)), np.full((60, 80, 4), 1e4)
    for _ in range(60):
        dq = rng.normal(0.0, 0.005, 4)
        flow[:] = J_true @ dq
        tracker.update(flow, *tracker.predict(J0, p0, dq))
    np.testing.assert_allclose(tracker._local.J, J_true, rtol=0.05, atol=2.0)
    # J_self: the dense J here knows nothing (0, variance 1e4); the fused one is the point's own.
    J_self, J_self_var = tracker.jacobian(J0, p0)
    np.testing.assert_allclose(J_self, J_true, rtol=0.05, atol=2.0)
    assert np.all(J_self_var < 0.05 * p0[0, 0])  # far below the dense variance
    # ``fuse`` is that fusion of a J and variances at the point given directly
    fused, fused_var = tracker.fuse(J0[0, 0], p0[0, 0])
    np.testing.assert_array_equal(fused, J_self)
    np.testing.assert_array_equal(fused_var, J_self_var)
    tracker.fuse_jacobian = False
    np.testing.assert_array_equal(tracker.jacobian(J0, p0)[0], 0.0)
    tracker.reset((40.0, 30.0))
    assert tracker._local is None  # a new point: learnt afresh
    given = (np.ones((2, 4)), np.ones(4))
    assert all(a is b for a, b in zip(tracker.fuse(*given), given, strict=True))  # no own J: as given


@pytest.mark.parametrize("local_rel_std, low, high", [(0.3, 0.7, 0.85), (None, 0.85, 0.95)])
def test_a_dense_jacobian_that_underestimates_the_motion_does_not_win_the_fusion(local_rel_std, low, high):
    """The point's own J is learnt while the dense J is right; then the dense J falls to half
    the true one (DIS's flow at a thin tip blends it with the background). For a fast motion
    the fused prediction must not lean on the smaller motion because it is smaller: each
    prediction's relative error is of the larger motion. With one relative term for both (the
    dense J's 0.3) the two weigh about alike (the weighting before that put 0.2 on the own J
    and predicted 0.6 of the motion); with the own J's smaller one (the default) the
    prediction is mostly the own J's."""
    rng = np.random.default_rng(3)
    J_true = rng.normal(0.0, 100.0, (2, 4))
    kwargs = {} if local_rel_std is None else {"local_rel_std": local_rel_std}
    tracker = SelfPointTracker(80, 60, **kwargs)
    tracker.reset((40.0, 30.0))
    flow = np.zeros((60, 80, 2), np.float32)
    dense, p = np.broadcast_to(J_true, (60, 80, 2, 4)).copy(), np.full((60, 80, 4), 1e-3)
    for _ in range(60):
        dq = rng.normal(0.0, 0.005, 4)
        flow[:] = J_true @ dq
        tracker.update(flow, *tracker.predict(dense, p, dq))
        tracker.point = np.array([40.0, 30.0])  # in the middle of the fields
    dq = 0.03 * J_true[0] / np.linalg.norm(J_true[0])  # a fast motion (several px)
    s_pred, _ = tracker.predict(0.5 * dense, p, dq)
    true = J_true @ dq
    assert np.linalg.norm(true) > 4.0
    share = float(s_pred @ true) / float(true @ true)  # of the true motion, along it
    assert low < share < high, share


def _lose_the_point_and_come_home(tracker, back_by: float):
    """The point at (40, 40) of a textured scene; the joints move it 1 px a frame to the right
    for 12 frames while the flow says 4 px (a person walking behind it, which the loose
    variance accepts, and the image moves with it), then the joints move back by ``back_by`` of
    that and stand still in the scene of the start. Returns the point's distance from its
    start."""
    rng = np.random.default_rng(2)
    scene = cv2.GaussianBlur(rng.uniform(0, 255, (80, 120)).astype(np.float32), (0, 0), 1.5).astype(np.uint8)
    J = np.zeros((80, 120, 2, 2))
    J[..., 0, 0] = 100.0  # px/rad: joint 0 moves the point right
    p = np.full((80, 120, 2), 1e3)
    flow = np.zeros((80, 120, 2), np.float32)
    home = np.array([40.0, 40.0])
    tracker.reset(home, scene)
    out = [0.01] * 12
    back = [-0.01] * round(12 * back_by)
    for k, step in enumerate(out + back + [0.0] * 5):
        dq = np.array([step, 0.0])
        flow[..., 0] = 4.0 if k < 12 else 100.0 * step
        s_pred, variance = tracker.predict(J, p, dq)
        image = _shifted(scene, (4.0 * (k + 1), 0.0)) if k < 12 else scene
        tracker.update(flow, s_pred, variance, image.astype(np.uint8))
    return float(np.linalg.norm(tracker.point - home))


@pytest.mark.parametrize(
    "home_tolerance, back_by, bound", [(0.01, 1.0, 0.05), (0.0, 1.0, None), (0.01, 0.75, None)]
)
def test_the_point_is_put_back_where_it_was_given_when_the_joints_return(home_tolerance, back_by, bound):
    """Loop closure: a track lost while the joints moved is found again once they stand still
    at the angles the point was given at; without it (``home_tolerance=0``), or with the
    joints short of those angles, the point stays where the lost track left it."""
    # The point's own J off: the lost track here moves with the joints, 4 px for their 1 both
    # ways, and an own J learnt from it would bring the point back by itself.
    tracker = SelfPointTracker(120, 80, home_tolerance=home_tolerance, local_memory=0)
    error = _lose_the_point_and_come_home(tracker, back_by)
    if bound is None:
        assert error > 20.0, error
    else:
        assert error < bound, error


def test_unconfirmed_counts_the_moving_frames_since_the_key_last_matched_and_those_rejected():
    """A texture moving 1 px a frame, the flow right: the key matches every frame. Then the
    tracked part is gone (a fresh texture under the point every frame, which no key matches)
    while the flow and the prediction still move the point: each moving frame counts, those
    whose flow the gate rejected count apart too, a still one does not (``unmatched`` counts
    every frame since the match, moving or not), and a new point starts again from 0."""
    rng = np.random.default_rng(5)

    def fresh():
        return cv2.GaussianBlur(rng.uniform(0, 255, (80, 100)).astype(np.float32), (0, 0), 1.5)

    texture = fresh()
    tracker = SelfPointTracker(100, 80)
    tracker.reset((40.0, 40.0), texture.astype(np.uint8))
    flow = np.zeros((80, 100, 2), np.float32)
    flow[..., 0] = 1.0
    for k in range(1, 6):
        tracker.update(flow, np.array([1.0, 0.0]), 4.0, _shifted(texture, (float(k), 0.0)).astype(np.uint8))
        assert tracker.unconfirmed == 0 and tracker.unmatched == 0
    for _ in range(5):
        tracker.update(flow, np.array([1.0, 0.0]), 4.0, fresh().astype(np.uint8))
    assert tracker.unconfirmed == 5 and tracker.unconfirmed_rejected == 0  # the flow agreed
    for _ in range(3):  # flow 9 px off the prediction, beyond the gate: the prediction carries it
        tracker.update(flow * 10, np.array([1.0, 0.0]), 4.0, fresh().astype(np.uint8))
        assert not tracker.accepted
    assert tracker.unconfirmed == 8 and tracker.unconfirmed_rejected == 3
    tracker.update(np.zeros_like(flow), np.zeros(2), 0.0, fresh().astype(np.uint8))
    assert tracker.unconfirmed == 8 and tracker.unconfirmed_rejected == 3 and tracker.unmatched == 9
    tracker.reset((40.0, 40.0), texture.astype(np.uint8))
    assert tracker.unconfirmed == 0 and tracker.unconfirmed_rejected == 0 and tracker.unmatched == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"home_tolerance": -1e-3}, "home_tolerance must be"),
        ({"key_motion": -1.0}, "key_motion must be"),
        ({"key_motion": float("nan")}, "key_motion must be"),
        ({"local_memory": 0.5}, "local_memory must be 0"),
        ({"local_memory": -3}, "local_memory must be"),
        ({"local_prior": 0}, "local_prior must be"),
        ({"local_rel_std": -0.1}, "local_rel_std must be"),
        ({"local_rel_std": float("inf")}, "local_rel_std must be"),
    ],
)
def test_bad_tracker_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SelfPointTracker(64, 48, **kwargs)


def test_bad_fields_raise_and_leave_the_tracker_as_it_was():
    """J, p, flow, image and dq of the wrong shape, or a NaN dq, are errors before anything
    moves: a NaN dq would make the point NaN for good, a smaller field would be read at its
    border."""
    rng = np.random.default_rng(0)
    tracker = SelfPointTracker(32, 24)
    tracker.reset((10.0, 10.0))
    J, p = rng.normal(0, 50, (24, 32, 2, 3)), np.full((24, 32, 3), 10.0)
    flow, image = np.zeros((24, 32, 2), np.float32), np.zeros((24, 32), np.uint8)
    s, variance = tracker.predict(J, p, np.full(3, 0.01))
    tracker.update(flow, s, variance, image)
    before = (tracker.point.copy(), tracker.own_jacobian)
    for call, match in [
        (lambda: tracker.predict(J, p, np.array([np.nan, 0.0, 0.0])), "dq must be finite"),
        (lambda: tracker.predict(J, p, np.zeros(2)), "one value per column of J"),
        (lambda: tracker.predict(J[:5, :5], p[:5, :5], np.zeros(3)), r"J must have shape \(24, 32, 2, 3\)"),
        (lambda: tracker.jacobian(J, p[..., :2]), r"p must have shape \(24, 32, 3\)"),
        (lambda: tracker.update(flow[:5, :5], s, variance), r"flow must have shape \(24, 32, 2\)"),
        (lambda: tracker.update(flow, s, variance, image[:10, :10]), "image must be the 32x24 camera frame"),
        (lambda: tracker.update(flow, np.array([np.nan, 0.0]), variance), "s_pred must be a finite"),
        (lambda: tracker.reset((1000.0, -5.0)), "finite pixel .* of the 32x24 image"),
    ]:
        with pytest.raises(ValueError, match=match):
            call()
    np.testing.assert_array_equal(tracker.point, before[0])
    np.testing.assert_array_equal(tracker.own_jacobian, before[1])
