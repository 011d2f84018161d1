"""Self-recognition (Algorithms 1 and 2), the motion-magnitude baseline, and the flow backends."""

import cv2
import numpy as np
import pytest

from conftest import rollout
from dije_gym import LABEL_ROBOT
from dije_gym.estimator import DenseJacobianEstimator
from dije_gym.flow import FLOW_BACKENDS, make_flow, to_grey
from dije_gym.resolution import downsample_flow, downsample_image
from dije_gym.self_recognition import (
    MotionGate,
    SelfRecognizer,
    kmeans,
    motion_magnitude_label,
    nearest,
    update_evaluations,
)


def scene_jacobian(rng, frame):
    """A 40x60 dense J: a robot block with a steady J, a 'person' block whose J jumps every
    frame (external motion does not correlate with dq), still background near zero."""
    J = rng.normal(0, 0.5, (40, 60, 2, 3)).astype(np.float32)
    robot = np.zeros((40, 60), bool)
    robot[5:20, 5:25] = True
    person = np.zeros((40, 60), bool)
    person[20:35, 35:55] = True
    J[robot] += np.array([[200, -50, 80], [30, 150, -120]], np.float32)
    J[person] += rng.normal(0, 200, (2, 3)).astype(np.float32)
    return J, robot, person


def test_the_steady_robot_is_self_and_the_still_background_is_not():
    rng = np.random.default_rng(0)
    rec = SelfRecognizer(kmeans_every=1, seed=0, evaluation="consistency")
    for frame in range(40):
        J, robot, person = scene_jacobian(rng, frame)
        label = rec.update(J).astype(bool)
    assert (label & robot).sum() / robot.sum() > 0.95
    assert (label & ~robot & ~person).mean() < 0.01


def test_evaluation_update_by_hand():
    previous = np.array([[10.0, 0.0], [0.0, 0.0], [0.0, 5.0]])
    evaluations = np.array([0.5, 0.3, 0.2])
    centres = np.array([[10.0, 1.0], [0.0, 0.1], [0.0, 5.0]])
    # nearest previous: 0, 1, 2; dist/|c| = 1/sqrt(101), 0.1/0.1 = 1, 0
    consistency = 1 / np.sqrt(np.array([1 / np.sqrt(101), 1.0, 0.0]) + 0.1)
    expected = evaluations * (0.1 * (consistency - 1) + 1)
    np.testing.assert_allclose(update_evaluations(centres, previous, evaluations), expected / expected.sum())
    # a zero centre has no consistency at all
    zero = update_evaluations(np.zeros((1, 2)), previous, evaluations)
    np.testing.assert_allclose(zero, [1.0])  # a lone cluster normalises to 1


def test_same_seed_same_labels_and_background_thread_agrees():
    def labels(background):
        rng = np.random.default_rng(3)
        rec = SelfRecognizer(kmeans_every=1, seed=7, background=background, evaluation="consistency")
        out = []
        for frame in range(30):
            J, *_ = scene_jacobian(rng, frame)
            out.append(rec.update(J))
            rec.join()  # deterministic here; a robot would not wait
        return np.array(out)

    a, b = labels(False), labels(False)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(labels(True)[-1], a[-1])


def test_no_label_before_the_first_clustering_and_reset():
    """No label before the first clustering; reset forgets the clusters and restarts the
    generator, so the same frames give the same labels again."""
    rng = np.random.default_rng(1)
    frames = [scene_jacobian(rng, frame)[0] for frame in range(12)]
    rec = SelfRecognizer(kmeans_every=5, seed=0, evaluation="consistency")
    assert not rec.assign(frames[0]).any()
    first = [rec.update(J) for J in frames]
    assert first[-1].any()  # the clusterings labelled the robot
    rec.reset()
    assert rec.centres is None and rec.frames == 0 and not rec.assign(frames[0]).any()
    again = [rec.update(J) for J in frames]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)


def test_kmeans_finds_separated_clusters():
    rng = np.random.default_rng(0)
    truth = np.array([[0, 0], [10, 0], [0, 10]], np.float32)
    data = np.concatenate([c + rng.normal(0, 0.3, (100, 2)) for c in truth]).astype(np.float32)
    centres = kmeans(data, 3, rng)
    order = nearest(truth, centres)
    np.testing.assert_allclose(centres[order], truth, atol=0.2)


def test_kmeans_iterations_are_lloyds_means():
    """The compiled Lloyd iterations against plain numpy ones from the same seeding: a centre
    is the mean of the rows nearest it, and one without rows stays where it was."""
    rng = np.random.default_rng(3)
    data = (rng.normal(0, 50, (3000, 8)) * (rng.random((3000, 1)) < 0.3)).astype(np.float32)
    seeded = kmeans(data, 5, np.random.default_rng(4), iterations=0)
    expected = seeded.copy()
    for _ in range(10):
        labels = nearest(data, expected)
        for c in range(5):
            if (labels == c).any():
                expected[c] = data[labels == c].mean(axis=0, dtype=np.float64)
    centres = kmeans(data, 5, np.random.default_rng(4), iterations=10)
    assert not np.allclose(centres, seeded)  # the iterations moved the centres
    np.testing.assert_allclose(centres, expected, rtol=1e-5, atol=1e-4)
    far = np.vstack([seeded[:4], np.full((1, 8), 1e6, np.float32)])  # no row is nearest it
    np.testing.assert_array_equal(kmeans(data, 5, rng, iterations=3, init=far)[4], far[4])


def test_a_self_clusters_pixel_is_self_only_with_a_record_of_its_own():
    """The band beside a limb: J like the limb's (it shares the limb's cluster) but a record
    the smeared flow only partly confirmed. With ``min_evidence`` it is not self; with 0 (the
    default) the whole cluster is."""
    rng = np.random.default_rng(0)
    J, robot, _ = scene_jacobian(rng, 0)
    band = np.zeros_like(robot)
    band[20:23, 5:25] = True  # the rows below the robot block
    J[band] = J[robot][:60]
    evidence = np.where(robot, 30.0, np.where(band, 12.0, -5.0)).astype(np.float32)
    labels = {}
    for least in (0.0, 20.0):
        rec = SelfRecognizer(seed=0, **({"min_evidence": least} if least else {}))
        labels[least] = rec.update(J, evidence).astype(bool)
    assert labels[0.0][band].all() and labels[0.0][robot].all()
    assert not labels[20.0][band].any() and labels[20.0][robot].all()
    np.testing.assert_array_equal(labels[20.0], labels[0.0] & (evidence >= 20.0))


def test_min_evidence_above_the_estimators_bound_raises(make_reach):
    import dije_gym

    env = make_reach()
    with pytest.raises(
        ValueError, match=r"min_evidence \(40.0\) is above the estimator's evidence_max \(30.0\)"
    ):
        dije_gym.DIJEWrapper(env, recognizer_kwargs={"min_evidence": 40.0})


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_clusters": 1},
        {"e_thresh": 1.5},
        {"kmeans_every": 0},
        {"sample": 2},
        {"evaluation": "nosuch"},
        {"evidence_share": 1.0},
        {"min_evidence": -1.0},
        {"min_evidence": float("nan")},
    ],
)
def test_bad_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        SelfRecognizer(**kwargs)


def test_motion_gate_rejects_motion_the_joints_do_not_explain():
    """Estimator and gate on a synthetic scene: a robot block moving as J_true dq, a person
    block walking on its own, still background. Every pixel starts labelled self."""
    rng = np.random.default_rng(0)
    height, width, nj = 30, 40, 3
    J_true = np.array([[150.0, -40.0, 60.0], [20.0, 120.0, -90.0]])
    robot = np.zeros((height, width), bool)
    robot[5:15, 5:18] = True
    person = np.zeros((height, width), bool)
    person[15:28, 22:38] = True
    est = DenseJacobianEstimator(height, width, nj, transport="none")
    gate = MotionGate()
    label = np.ones((height, width), np.uint8)
    heading = 0.0
    for _ in range(60):
        dq = rng.normal(0, 0.01, nj)
        heading += rng.normal(0, 0.3)
        flow = np.zeros((height, width, 2), np.float32)
        flow[robot] = J_true @ dq + rng.normal(0, 0.05, 2)
        flow[person] = [np.cos(heading), np.sin(heading)]
        est.step(flow, dq)
        gated = gate.update(label, flow, est.innovation)
    assert gated.dtype == np.uint8
    assert gated[robot].mean() > 0.95
    assert gated[person].mean() == 0.0
    assert gated[~robot & ~person].all()  # still pixels are the clustering's to judge


def test_motion_gate_rejects_a_still_patch_whose_J_predicts_motion():
    """A person standing still with an arm-like J (learnt while they happened to move with the
    arm): the flow there is 0 while J dq is not, so the innovation is all of the expected
    motion."""
    rng = np.random.default_rng(1)
    height, width, nj = 20, 30, 3
    J_true = np.array([[150.0, -40.0, 60.0], [20.0, 120.0, -90.0]], np.float32)
    robot = np.zeros((height, width), bool)
    robot[2:10, 2:12] = True
    statue = np.zeros((height, width), bool)
    statue[12:18, 15:25] = True
    est = DenseJacobianEstimator(height, width, nj, transport="none")
    est.J[robot | statue] = J_true
    est.p[...] = 10.0  # confident: J changes little over the few frames
    gate = MotionGate()
    label = np.ones((height, width), np.uint8)
    for _ in range(3):
        dq = rng.normal(0, 0.01, nj).astype(np.float32)
        flow = np.zeros((height, width, 2), np.float32)
        flow[robot] = J_true @ dq
        est.step(flow, dq)
        gated = gate.update(label, flow, est.innovation)
    assert gated[robot].all()
    assert not gated[statue].any()
    assert gated[~robot & ~statue].all()


@pytest.mark.parametrize("moving_now", [True, False])
def test_motion_gate_averages_by_hand(moving_now):
    gate = MotionGate(ratio=0.5, alpha=0.5, min_motion=0.1, moving_now=moving_now)
    label = np.ones((1, 2), np.uint8)
    flow = np.array([[[1.0, 0.0], [1.0, 0.0]]], np.float32)
    # pixel 0: innovation 0.6 (energy 0.36 < 0.5), pixel 1: 0.8 (0.64 > 0.5)
    out = gate.update(label, flow, np.array([[[0.6, 0.0], [0.8, 0.0]]], np.float32))
    np.testing.assert_array_equal(out, [[1, 0]])
    # averages: motion (1 + 0) / 2 = 0.5; pixel 1's innovation energy (0.64 + 0) / 2 = 0.32 > 0.25.
    # The pixels stopped: judged on the averages alone, pixel 1 stays rejected; judged only
    # while it moves, it gets the clustering's label back at once.
    out = gate.update(label, np.zeros_like(flow), np.zeros_like(flow))
    np.testing.assert_allclose(gate.motion, [[0.5, 0.5]])
    np.testing.assert_allclose(gate.unexplained, [[0.18, 0.32]])
    np.testing.assert_array_equal(out, [[1, 1]] if moving_now else [[1, 0]])
    # moving again (this frame's energy 0.25 > 0.1) with the motion explained: the averages
    # (motion 0.375, pixel 1's innovation 0.16 < 0.1875) let it through either way
    out = gate.update(label, flow * 0.5, np.zeros_like(flow))
    np.testing.assert_allclose(gate.unexplained, [[0.09, 0.16]])
    np.testing.assert_array_equal(out, [[1, 1]])
    # a pixel predicted to move that does not (energy of J dq alone) is judged this frame
    out = gate.update(label, np.zeros_like(flow), -flow)
    np.testing.assert_array_equal(out, [[0, 0]])
    gate.reset()
    assert gate.update(label, np.zeros_like(flow), np.zeros_like(flow)).all()


def test_the_gates_verdict_masks_a_label_as_update_does():
    """``advance`` folds in the frame as ``update`` does and returns its verdict, so that a
    label masked with it afterwards is ``update``'s output, frame after frame."""
    rng = np.random.default_rng(2)
    with_label, verdict_only = MotionGate(), MotionGate()
    for _ in range(12):
        label = rng.integers(0, 2, (6, 8)).astype(np.uint8)
        flow = rng.normal(0.0, 1.0, (6, 8, 2)).astype(np.float32)
        innovation = (flow * rng.uniform(0.0, 1.0, (6, 8, 1))).astype(np.float32)
        out = with_label.update(label, flow, innovation)
        keep = verdict_only.advance(flow, innovation)
        assert keep.dtype == np.uint8 and set(np.unique(keep)) <= {0, 1}
        np.testing.assert_array_equal(label & keep, out)
        np.testing.assert_array_equal(verdict_only.unexplained, with_label.unexplained)
    assert 0 < keep.sum() < keep.size  # some kept, some rejected


@pytest.mark.parametrize("kwargs", [{"ratio": 0}, {"alpha": 0}, {"alpha": 1.5}, {"min_motion": -1}])
def test_motion_gate_bad_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        MotionGate(**kwargs)


def test_motion_gate_shape_mismatch_raises():
    with pytest.raises(ValueError, match="must be"):
        MotionGate().update(np.ones((4, 4), np.uint8), np.zeros((4, 5, 2)), np.zeros((4, 5, 2)))
    with pytest.raises(ValueError, match="must be"):
        MotionGate().advance(np.zeros((4, 5, 2)), np.zeros((4, 4, 2)))


def test_motion_magnitude_label():
    flow = np.zeros((4, 4, 2), np.float32)
    flow[1, 1] = [0.6, 0.0]
    flow[2, 2] = [0.2, 0.2]
    flow[3, 3] = [np.nan, 5.0]  # the finite component counts
    flow[0, 1] = [np.nan, np.nan]  # nothing finite: not self
    flow[0, 2] = [np.inf, 0.0]
    flow[0, 3] = [-np.inf, np.inf]
    flow[1, 2] = [0.3, 0.4]  # |flow| = 0.5 exactly: not above the threshold
    flow[1, 3] = [0.0, -0.51]
    label = motion_magnitude_label(flow, threshold=0.5)
    expected = np.zeros((4, 4), np.uint8)
    expected[1, 1] = expected[3, 3] = expected[1, 3] = 1
    assert label.dtype == np.uint8
    np.testing.assert_array_equal(label, expected)


@pytest.mark.parametrize("name", ["farneback", "dis_fast", "dis_medium", "dis_lean", "dis_changed"])
def test_flow_backends_follow_the_current_frame_convention(make_reach, name):
    """Against the exact flow on moving robot pixels; the opposite sign would be ~200 % off."""
    env = make_reach(distractor="none")
    frames = rollout(env, seed=0, steps=12)
    gt = env.unwrapped.ground_truth()
    flow = make_flow(name)(frames[-2]["image"], frames[-1]["image"])
    assert flow.shape == (240, 320, 2) and flow.dtype == np.float32
    mask = (gt.labels == LABEL_ROBOT) & gt.flow_valid & (np.linalg.norm(gt.flow, axis=-1) > 1.0)
    assert mask.sum() > 500
    rel = np.linalg.norm(flow[mask] - gt.flow[mask], axis=1) / np.linalg.norm(gt.flow[mask], axis=1)
    assert np.median(rel) < 0.25, np.median(rel)


def test_dis_on_averaged_frames_searches_on_the_camera_frames_grid(make_reach):
    """DIS medium stops at half the frame's resolution: on frames averaged over 2 x 2 cells
    that is a quarter of the camera's, unless ``scale`` tells it to go a level lower."""
    env = make_reach(distractor="none")
    frames = rollout(env, seed=0, steps=12)
    gt = env.unwrapped.ground_truth()
    previous, current = (downsample_image(f["image"], 2) for f in frames[-2:])
    truth = downsample_flow(gt.flow, 2)
    valid = downsample_image(((gt.labels == LABEL_ROBOT) & gt.flow_valid).astype(np.uint8), 2) == 1
    mask = valid & (np.linalg.norm(truth, axis=-1) > 0.5)
    assert mask.sum() > 100
    errors = {}
    for scale in (1, 2):
        flow = make_flow("dis_medium", scale=scale)(previous, current)
        errors[scale] = np.median(
            np.linalg.norm(flow[mask] - truth[mask], axis=1) / np.linalg.norm(truth[mask], axis=1)
        )
    assert errors[2] < 0.25 and errors[2] < 0.7 * errors[1], errors


def _fast_arm_frames(env, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The last two frames of 8 at full speed on two joints (~7 px a frame)."""
    obs, _ = env.reset(seed=seed)
    action = np.zeros(env.action_space.shape, np.float32)
    action[0], action[3] = 1.0, -1.0
    for _ in range(8):
        previous = obs["image"]
        obs, *_ = env.step(action)
    return previous, obs["image"]


def test_the_still_test_clears_flow_spread_onto_static_background(make_reach):
    """A fast arm (full speed on two joints, ~7 px a frame): DIS spreads its motion onto the
    static background around it; the still test clears most of that and leaves the arm's own
    flow as it was."""
    env = make_reach(distractor="none")
    previous, current = _fast_arm_frames(env, seed=0)
    gt = env.unwrapped.ground_truth()
    speed = np.linalg.norm(gt.flow, axis=-1)
    static = (gt.labels != LABEL_ROBOT) & gt.flow_valid & (speed < 0.1)
    robot = (gt.labels == LABEL_ROBOT) & gt.flow_valid & (speed > 1.0)
    assert static.sum() > 10_000 and robot.sum() > 5_000
    spread, error = {}, {}
    for still in (False, True):
        flow = make_flow("dis_medium", still_test=still)(previous, current)
        spread[still] = int((np.linalg.norm(flow[static], axis=-1) > 0.5).sum())
        error[still] = np.median(np.linalg.norm(flow[robot] - gt.flow[robot], axis=1) / speed[robot])
    assert spread[False] > 1000 and spread[True] < 0.5 * spread[False], spread
    assert error[True] < 1.1 * error[False] + 0.005, error


def test_the_still_test_zeroes_every_pixel_whose_neighbourhood_did_not_change(make_reach):
    """Next to a limb the still test's window holds the limb's change and can keep DIS's
    spread flow; a pixel whose 3 x 3 neighbourhood is exactly unchanged did not move and gets
    none. The arm itself (changed pixels) keeps its flow."""
    env = make_reach(distractor="none")
    previous, current = _fast_arm_frames(env, seed=1)
    grey, prev_grey = to_grey(current), to_grey(previous)
    change = np.abs(grey.astype(int) - prev_grey.astype(int))
    padded = np.pad(change, 1)
    neighbourhood = np.max([padded[i : i + 240, j : j + 320] for i in range(3) for j in range(3)], axis=0)
    unchanged = neighbourhood == 0
    raw = make_flow("dis_medium", still_test=False)(previous, current)
    flow = make_flow("dis_medium")(previous, current)
    assert (np.linalg.norm(raw[unchanged], axis=-1) > 0.5).sum() > 500  # DIS spreads the motion
    np.testing.assert_array_equal(flow[unchanged], 0.0)
    gt = env.unwrapped.ground_truth()
    robot = (gt.labels == LABEL_ROBOT) & gt.flow_valid & (np.linalg.norm(gt.flow, axis=-1) > 1.0)
    assert (np.linalg.norm(flow[robot], axis=-1) > 0.5).mean() > 0.9


def _arm_beside_a_swaying_person() -> tuple[np.ndarray, np.ndarray]:
    """Textured frames: the columns left of 120 (an arm) move 3 px right, the rest (a seated
    person) sways 0.3 px."""
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.integers(0, 256, (240, 400)).astype(np.float32), (0, 0), 1.5)
    texture = cv2.normalize(texture, None, 0, 255, cv2.NORM_MINMAX)

    def shifted(dx: float) -> np.ndarray:
        return cv2.warpAffine(
            texture, np.float32([[1, 0, dx], [0, 1, 0]]), (400, 240), borderMode=cv2.BORDER_REFLECT
        )

    def frame(arm: float, person: float) -> np.ndarray:
        image = shifted(person)
        image[:, :160] = shifted(arm)[:, :160]
        return np.clip(image[:, 40:360], 0, 255).astype(np.uint8)

    return frame(0.0, 0.0), frame(3.0, 0.3)


def test_the_refute_test_zeroes_the_arms_motion_spread_onto_a_person_whose_J_claims_it():
    """DIS spreads the arm's 3 px onto the swaying person beside it, and the 7 x 7 still test
    keeps it (its window holds the arm's change). Where the person's J predicts the arm's
    motion (as it does once learnt from that flow), the refute test zeroes most of it; the arm,
    whose J predicts its motion, keeps its flow; a J of 0 (nothing learnt) refutes nothing."""
    previous, current = _arm_beside_a_swaying_person()
    claim = np.zeros((240, 320, 2), np.float32)
    claim[..., 0] = 3.0
    plain = make_flow("dis_medium", refute_box=0)(previous, current, claim)
    backend = make_flow("dis_medium")  # the refute test is on by default
    assert backend.refute_box == 3
    refuted = backend(previous, current, claim)
    np.testing.assert_array_equal(backend.unrefuted, plain)  # what the tracker gets
    band, arm = np.s_[:, 120:125], np.s_[:, :115]

    def moving(flow: np.ndarray) -> float:
        return float((np.linalg.norm(flow, axis=-1) > 0.5).mean())

    assert moving(plain[band]) > 0.5 and moving(refuted[band]) < 0.6 * moving(plain[band])
    assert moving(refuted[arm]) > 0.99
    np.testing.assert_allclose(np.median(refuted[arm], axis=(0, 1)), [3.0, 0.0], atol=0.05)
    unlearnt = make_flow("dis_medium", refute_box=3)(previous, current, np.zeros_like(claim))
    np.testing.assert_array_equal(unlearnt, plain)


def test_the_refute_test_is_on_at_the_camera_pixels_with_the_still_test_only():
    assert make_flow("dis_medium").refute_box == make_flow("farneback").refute_box == 3
    assert make_flow("dis_medium", scale=2).refute_box == 0  # not measured on cells
    assert make_flow("dis_medium", still_test=False).refute_box == 0
    assert make_flow("dis_medium", scale=2, refute_box=3).uses_prediction


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"refute_box": 2}, "refute_box must be 0 .off. or an odd number of pixels, got 2"),
        ({"refute_box": -1}, "refute_box must be a positive int"),
        ({"refute_box": 3, "still_test": False}, r"refute_box needs the still test"),
        ({"refute_box": 0, "source_test": True, "still_test": False}, r"source_test needs the still test"),
        ({"source_stayed": -0.5}, r"source_stayed must be a finite number >= 0.0 \(share\), got -0.5"),
        ({"source_stayed": float("nan")}, r"source_stayed must be a finite number"),
    ],
)
def test_bad_refute_boxes_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_flow("dis_medium", **kwargs)
    for option, value in (("refute_box", 3), ("source_test", True), ("source_stayed", 1.0)):
        with pytest.raises(ValueError, match="source_stayed apply to the OpenCV backends, not to 'gt'"):
            make_flow("gt", lambda: None, **{option: value})


def test_ground_truth_flow_backend_marks_invalid_pixels_nan(make_reach):
    env = make_reach(distractor="walk")
    rollout(env, seed=0, steps=5)
    flow = make_flow("gt", env.unwrapped.ground_truth)()
    gt = env.unwrapped.ground_truth()
    np.testing.assert_array_equal(np.isnan(flow[..., 0]), ~gt.flow_valid)


def test_dis_settings_reach_opencv_and_change_the_flow(make_reach):
    """The settings land on OpenCV's DIS object (FinestScale in the camera's levels, less what
    ``scale`` averaged), and a coarser patch grid gives another flow than the backend's own."""
    lean = make_flow("dis_lean", scale=2, dis_settings={"PatchStride": 8, "UseSpatialPropagation": False})
    assert lean._dis.getPatchStride() == 8 and lean._dis.getPatchSize() == 8
    assert lean._dis.getGradientDescentIterations() == 12 and not lean._dis.getUseSpatialPropagation()
    assert make_flow("dis_medium", dis_settings={"FinestScale": 2}, scale=2)._dis.getFinestScale() == 1
    env = make_reach(distractor="none")
    frames = rollout(env, seed=0, steps=12)
    own = make_flow("dis_medium")(frames[-2]["image"], frames[-1]["image"])
    coarse = make_flow("dis_medium", dis_settings={"PatchStride": 8})(
        frames[-2]["image"], frames[-1]["image"]
    )
    assert np.abs(own - coarse).max() > 0.1


@pytest.mark.parametrize(
    ("name", "settings", "message"),
    [
        ("dis_lean", {"PatchStrde": 6}, "unknown DIS setting 'PatchStrde'; valid: FinestScale, PatchSize"),
        ("dis_lean", {"PatchStride": 0}, "PatchStride must be an integer >= 1, got 0"),
        ("dis_lean", {"PatchStride": 4.5}, "PatchStride must be an integer >= 1"),
        ("dis_lean", {"PatchSize": True}, "PatchSize must be an integer >= 2"),
        ("dis", {"VariationalRefinementAlpha": float("nan")}, "Alpha must be a number >= 0"),
        ("dis", {"UseSpatialPropagation": 1}, "UseSpatialPropagation must be true or false"),
        ("dis_lean", {"PatchStride": 9}, r"PatchStride \(9\) must not exceed PatchSize \(8\)"),
        ("farneback", {"PatchStride": 6}, "apply to the DIS backends .* not 'farneback'"),
    ],
)
def test_bad_dis_settings_raise(name, settings, message):
    with pytest.raises(ValueError, match=message):
        make_flow(name, dis_settings=settings)


@pytest.mark.parametrize("name", ["dis", "dis_lean", "farneback"])
def test_frames_too_small_for_a_flow_raise_a_value_error(name):
    with pytest.raises(ValueError, match="frames must hold pixels"):
        make_flow(name)(np.zeros((0, 0), np.uint8), np.zeros((0, 0), np.uint8))
    if name != "farneback":
        with pytest.raises(ValueError, match=f"{name} cannot compute flow on 4x4 frames: .*12"):
            make_flow(name)(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8))


def test_a_bad_jacobian_is_rejected_before_the_clustering_draws():
    rng = np.random.default_rng(0)
    J = rng.normal(0, 1, (12, 16, 2, 3)).astype(np.float32)
    evidence = rng.uniform(-5, 20, (12, 16)).astype(np.float32)
    recognizer, twin = SelfRecognizer(seed=5), SelfRecognizer(seed=5)
    bad = J.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="J must be finite"):
        recognizer.update(bad, evidence)
    with pytest.raises(ValueError, match=r"J must be a dense Jacobian of shape \(H, W, 2, Nj\)"):
        recognizer.update(J[..., 0, :], evidence)
    # its generator untouched
    np.testing.assert_array_equal(recognizer.update(J, evidence), twin.update(J, evidence))
    np.testing.assert_array_equal(recognizer.centres, twin.centres)


def test_a_guided_flow_follows_a_thin_limb_that_dis_alone_loses():
    # A textured bar 14 px wide moves 16 px a frame over textured background: DIS's coarsest
    # level loses it; started from the predicted flow it follows it.
    rng = np.random.default_rng(0)
    height, width, speed = 240, 320, 16

    def texture(shape, sigma):
        return cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), sigma)

    background, bar = texture((height, width), 2.0), texture((height, 14), 1.5) * 0.5 + 60

    def frame(x0):
        image = background.copy()
        image[20:220, x0 : x0 + 14] = bar[20:220]
        return np.clip(image, 0, 255).astype(np.uint8)

    previous, current = frame(100), frame(100 + speed)
    inside = np.zeros((height, width), bool)
    inside[30:210, 102 + speed : 112 + speed] = True
    predicted = np.zeros((height, width, 2), np.float32)
    predicted[20:220, 100 + speed : 114 + speed, 0] = speed
    plain = make_flow("dis_medium")(previous, current)
    guided_backend = make_flow("dis_medium", guided=True, refute_box=0)  # the guided run alone
    guided = guided_backend(previous, current, predicted)

    def error(flow):
        return float(np.median(np.abs(flow[inside] - (speed, 0)).max(axis=-1)))

    assert error(plain) > 10
    assert error(guided) < 2
    np.testing.assert_array_equal(guided[:, 200:], 0)  # the still background stays still
    # no prediction, or a slow one: the plain flow, bit for bit
    np.testing.assert_array_equal(guided_backend(previous, current), plain)
    np.testing.assert_array_equal(guided_backend(previous, current, predicted * 0.4), plain)
    # On 2 x 2 cells (DIJEWrapper(scale=2)) a frame's pixel is two of the camera's: the same
    # 6.4 px prediction is 12.8 camera px, above GUIDE_PX, and the guided run takes part.
    half_plain = make_flow("dis_medium", scale=2)(previous, current)
    half_guided = make_flow("dis_medium", scale=2, guided=True)(previous, current, predicted * 0.4)
    assert not np.array_equal(half_guided, half_plain)
    assert make_flow("dis_medium", scale=2, guided=True)(previous, current, predicted * 0.2).tobytes() == (
        half_plain.tobytes()
    )  # 3.2 px, 6.4 camera px: below it
    with pytest.raises(ValueError, match="predicted flow must be finite of shape"):
        guided_backend(previous, current, predicted[:10])
    with pytest.raises(ValueError, match="predicted flow must be finite"):
        guided_backend(previous, current, np.full_like(predicted, np.nan))


def test_flow_backend_errors():
    with pytest.raises(ValueError, match="farneback"):
        make_flow("raft")
    with pytest.raises(ValueError, match="ground_truth"):
        make_flow("gt")
    with pytest.raises(ValueError, match="not to 'gt'"):
        make_flow("gt", lambda: None, dis_settings={"PatchStride": 6})
    with pytest.raises(ValueError, match="uint8"):
        make_flow("dis")(np.zeros((4, 4, 3)), np.zeros((4, 4, 3)))
    assert make_flow("dis").guided and make_flow("dis_lean").guided and not make_flow("farneback").guided
    with pytest.raises(ValueError, match="guided flow needs a DIS backend"):
        make_flow("farneback", guided=True)
    with pytest.raises(ValueError, match="not to 'gt'"):
        make_flow("gt", lambda: None, guided=True)
    for box in (0, 4, 2.0, True):
        with pytest.raises(ValueError, match="still_box must be (an odd|a positive int) number of pixels"):
            make_flow("dis", still_box=box)
    assert "dis_medium" in FLOW_BACKENDS


def test_a_little_confirmed_strip_joins_the_limb_only_when_confirmed_pixels_count_in_full():
    """The last strip a slowing limb covered, after the clustering: the limb's J with a record
    of only 2 px^2. Weighed by its record (the default) its J lies nearest the background's
    centre; ``confirmed_in_full`` weighs it as the limb's. A pixel with no positive record stays
    out either way."""
    rng = np.random.default_rng(0)
    J, robot, _ = scene_jacobian(rng, 0)
    evidence = np.where(robot, 30.0, -5.0).astype(np.float32)
    strip = np.zeros_like(robot)
    strip[20:23, 5:25] = True  # the rows below the robot block
    unconfirmed = strip.copy()
    unconfirmed[:, 5:15] = False
    confirmed = strip & ~unconfirmed
    J_then = J.copy()
    J_then[strip] = J[robot][:60]
    evidence_then = evidence.copy()
    evidence_then[confirmed] = 2.0
    evidence_then[unconfirmed] = -1.0
    labels = {}
    for full in (False, True):
        rec = SelfRecognizer(seed=0, confirmed_in_full=full)
        rec.update(J, evidence)  # the clustering, before the strip was covered
        labels[full] = rec.assign(J_then, evidence_then).astype(bool)
        assert labels[full][robot].all()
        assert not labels[full][unconfirmed].any()
    assert not labels[False][confirmed].any()
    assert labels[True][confirmed].all()
