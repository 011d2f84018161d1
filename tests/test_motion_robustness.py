"""Self-recognition that holds off the babbling protocol: smooth single-direction motion, ghosts
of J left on still background, stillness, and a short episode of every motion family."""

import json

import numpy as np
import pytest

from dije_gym.baselines.bench.estimator import estimator_episode, summarize
from dije_gym.baselines.controllers.motions import MOTIONS, make_motion
from dije_gym.estimator import DenseJacobianEstimator
from dije_gym.flow import to_grey
from dije_gym.resolution import downsample_image
from dije_gym.self_recognition import MotionGate, SelfRecognizer

H, W, NJ = 48, 64, 2
# The patch moves with joint 0 only (smooth, one direction): J = d(u, v) / dq.
J_PATCH = np.array([[150.0, 90.0], [0.0, -60.0]], np.float32)


def _patch_scene(frames: int, evaluation: str, ghost_evidence: float = 0.0, **estimator_kwargs):
    """A 12x12 patch that slides back and forth with joint 0 alone (a smooth, sinusoidal
    trajectory; whole pixels a frame so that image and flow agree exactly), and its exact flow
    each frame. A still 'ghost' patch starts with an arm-like J, as the arm leaves behind when
    it sweeps over background with few directions excited, and ``ghost_evidence`` (a record the
    flow confirmed while the arm was there). Returns the last label and masks."""
    est = DenseJacobianEstimator(H, W, NJ, **estimator_kwargs)
    rec = SelfRecognizer(kmeans_every=5, seed=0, evaluation=evaluation)
    gate = MotionGate()
    ghost = np.zeros((H, W), bool)
    ghost[30:42, 45:60] = True
    est.J[ghost] = [[0.0, 90.0], [0.0, -60.0]]  # J along the joint that never moves
    est.evidence[ghost] = ghost_evidence
    left = 10
    label = None
    for k in range(1, frames + 1):
        step = int(round(10 + 12 * (1 - np.cos(2 * np.pi * k / 90)))) - left  # px this frame
        left += step
        dq = np.array([step / J_PATCH[0, 0], 0.0], np.float32)
        patch = np.zeros((H, W), bool)
        patch[8:20, left : left + 12] = True
        flow = np.zeros((H, W, 2), np.float32)
        flow[patch] = J_PATCH @ dq
        est.step(flow, dq)
        label = gate.update(rec.update(est.J, est.evidence), flow, est.innovation).astype(bool)
    return label, patch, ghost, est


def test_smooth_single_direction_motion_labels_the_patch_and_not_a_still_ghost():
    label, patch, ghost, est = _patch_scene(150, "evidence")
    assert (label & patch).sum() / patch.sum() > 0.8
    assert not (label & ghost).any()
    assert est.evidence[patch].mean() > 0 and est.evidence[ghost].max() <= 0


def test_a_confirmed_ghost_the_motion_does_not_excite_loses_the_label_by_the_decay():
    """The ghost a reach leaves where the arm held: its record was confirmed while the arm was
    there, and the motion since never moves the joint its J is about, so nothing contradicts it.
    Only the decay a moving frame takes its label; the moving patch keeps its own."""
    kept, _, ghost, _ = _patch_scene(300, "evidence", ghost_evidence=30.0, evidence_decay=0.0)
    assert (kept & ghost).sum() / ghost.sum() > 0.5
    # the decay measured at a 320 px wide camera (this scene's patch moves as far a frame)
    label, patch, ghost, est = _patch_scene(300, "evidence", ghost_evidence=30.0, evidence_decay=0.2)
    assert not (label & ghost).any() and est.evidence[ghost].max() <= 0
    assert (label & patch).sum() / patch.sum() > 0.8


def test_the_decay_stops_while_the_joints_are_still():
    est = DenseJacobianEstimator(1, 2, 2, transport="none", evidence_decay=0.5)
    est.J[0, 0] = [[100.0, 0.0], [0.0, 0.0]]
    est.evidence[...] = 10.0
    for dq in ([0.0, 0.0], [1e-5, 0.0]):  # still, then an arm settling after a stop
        for _ in range(100):
            est.step(np.zeros((1, 2, 2), np.float32), np.array(dq, np.float32))
    np.testing.assert_allclose(est.evidence[0], 10.0, atol=0.01)  # 100 x 0.5 x (1e-5 / 1e-3)^2
    before = est.evidence.copy()
    dq = np.array([0.0, 0.01], np.float32)  # joint 1 moves; pixel 0's J is about joint 0
    for _ in range(10):
        est.step(np.zeros((1, 2, 2), np.float32), dq)
    np.testing.assert_allclose(before - est.evidence, 10 * 0.5, atol=1e-4)


def test_below_decay_dq_the_decay_scales_with_the_squared_joint_motion():
    """evidence_decay * min(1, |dq|^2 / DECAY_DQ^2), computed here, not by the estimator: half
    of DECAY_DQ loses a quarter of the decay a frame, on a pixel whose J predicts no motion."""
    from dije_gym.estimator import DECAY_DQ

    est = DenseJacobianEstimator(1, 2, 2, transport="none", evidence_decay=0.5)
    est.evidence[...] = 10.0
    for scale in (0.5, 0.9, 1.0, 3.0):
        dq = np.array([scale * DECAY_DQ, 0.0], np.float32)
        expected = 0.5 * min(1.0, float(dq @ dq) / DECAY_DQ**2)
        before = est.evidence.copy()
        est.step(np.zeros((1, 2, 2), np.float32), dq)
        np.testing.assert_allclose(before - est.evidence, expected, rtol=1e-4)


def test_the_papers_consistency_rule_keeps_a_steady_ghost_as_self():
    """Why the evidence evaluation exists: a ghost's J is as steady as the arm's, which is all
    that Algorithm 1's Consistency rewards."""
    label, patch, ghost, _ = _patch_scene(150, "consistency")
    assert (label & ghost).sum() / ghost.sum() > 0.5


def test_evidence_gains_explained_motion_and_loses_unexplained():
    est = DenseJacobianEstimator(1, 3, 1, transport="none", evidence_ratio=0.25, evidence_max=50.0)
    est.J[0, :, 0, 0] = [100.0, 0.0, 100.0]
    dq = np.array([0.02], np.float32)
    # pixel 0 moves as J predicts (2 px); pixel 1 moves without a J; pixel 2's J predicts 2 px of
    # motion that does not happen
    flow = np.array([[[2.0, 0.0], [1.0, 0.0], [0.0, 0.0]]], np.float32)
    J_prior = est.J.copy()
    est.step(flow, dq)
    explained = (J_prior[0, :, :, 0] * 0.02) ** 2  # |J dq|^2 before the update
    innovation = flow[0] - J_prior[0, :, :, 0] * 0.02
    expected = explained.sum(-1) - (innovation**2).sum(-1) / 0.25 - est.evidence_decay
    np.testing.assert_allclose(est.evidence[0], expected, rtol=1e-5)
    assert est.evidence[0, 0] > 0 > est.evidence[0, 2] and est.evidence[0, 1] < 0
    for _ in range(100):
        est.step(flow, dq)
    assert np.abs(est.evidence).max() <= 50.0


def test_evidence_moves_with_the_content():
    est = DenseJacobianEstimator(20, 30, 1)
    est.J[:, 10:14, 0, 0] = 100.0  # a band moving 2 px right per frame for dq = 0.02
    est.evidence[:, 10:14] = 7.0
    flow = np.zeros((20, 30, 2), np.float32)
    flow[:, 12:16, 0] = 2.0
    est.step(flow, np.array([0.02], np.float32))
    assert est.evidence[5, 13] > 7.0 and est.evidence[5, 15] > 7.0
    assert est.evidence[5, 10] <= 0.0  # uncovered background


def test_a_refuted_record_regains_only_from_a_change_of_the_flow_that_J_predicts():
    # Two joints, dq in three directions in turn, 15 frames each. An "arm" patch moves as a
    # fixed J says; a "person" patch walks steadily whatever dq does. No single J fits the
    # person in all three directions, so each new direction refutes it; within a direction a
    # J fitted to its walk predicts it again. The default rule lets it regain a record there,
    # refuted_evidence keeps it refuted; the arm's record is full at the end either way.
    directions = [np.array(d, np.float32) for d in ([0.01, 0.0], [0.0, 0.01], [-0.007, -0.007])]
    J_arm = np.array([[300.0, 0.0], [0.0, 300.0]], np.float32)
    records = {}
    for refuted in (0.0, 10.0):
        est = DenseJacobianEstimator(
            10, 20, 2, transport="none", refuted_evidence=refuted, contradicted_evidence=0.0
        )
        person = []
        for k in range(180):
            dq = directions[(k // 15) % 3]
            flow = np.zeros((10, 20, 2), np.float32)
            flow[:, :10] = J_arm @ dq
            flow[:, 10:] = (1.5, 0.0)
            est.step(flow, dq)
            person.append(est.evidence[5, 15])
        assert est.evidence[5, 5] == est.evidence_max  # the arm
        records[refuted] = np.array(person[45:])
    assert records[0.0].max() > -10.0  # regained within a direction
    np.testing.assert_array_equal(records[10.0], -30.0)  # stays refuted


def test_a_contradicted_record_stays_down_while_J_fits_a_steady_walk_again():
    # Two joints, one at a time for 12 frames, each turning back on its next turn (as
    # ``JointSteps`` does). The "arm" patch moves as a fixed J says; the "person" walks steadily
    # right. Within a segment J fits the walk and predicts it; at each new segment the column
    # fitted a segment or two before predicts the walk backwards. The default rule lets the
    # record climb back to the top within every segment; with contradicted_evidence it falls
    # deep at each turn and stays below 0.
    J_arm = np.array([[150.0, 0.0], [0.0, 150.0]], np.float32)
    turns = [(0, 1.0), (1, 1.0), (0, -1.0), (1, -1.0)]
    records = {}
    for contradicted in (0.0, 300.0):
        est = DenseJacobianEstimator(10, 20, 2, transport="none", contradicted_evidence=contradicted)
        person, arm = [], []
        for k in range(192):
            joint, sign = turns[(k // 12) % 4]
            dq = np.zeros(2, np.float32)
            dq[joint] = 0.02 * sign
            flow = np.zeros((10, 20, 2), np.float32)
            flow[:, :10] = J_arm @ dq
            flow[:, 10:] = (3.0, 0.0)
            est.step(flow, dq)
            person.append(est.evidence[5, 15])
            arm.append(est.evidence[5, 5])
        assert min(arm[48:]) == est.evidence_max  # the arm, through every turn
        assert est.evidence.min() >= est.lowest_record
        records[contradicted] = np.array(person[48:])
    assert records[0.0].max() == 30.0  # the walk regains the full record within a segment
    assert records[300.0].max() < -100.0


def _wake_scene(source_test: bool, frames: int = 20, smear: int = 4, sway: bool = False, stayed: float = 0.0):
    """A textured bar sliding right 2 px a frame over a textured still background (the arm's
    forearm over the floor), its J learnt and its record full, with the flow DIS gives such a
    scene: the bar's motion on the bar and, smeared, on the ``smear`` px of background it has
    just uncovered. With ``sway`` the background is a smooth texture swaying up and down 1 px
    a frame (a seated person behind the arm), ``stayed`` the source test's relative bound.
    Returns the record, the bar's mask and the wake: the smeared strip but its pixel next to
    the bar (whose source's window holds the bar's change)."""
    import cv2

    from dije_gym.flow import to_grey, unsourced

    rng = np.random.default_rng(0)
    background = rng.integers(0, 256, (H + 1, W, 3), np.uint8)
    if sway:  # smooth enough that a 1 px sway changes it less than a shift by the smear does
        background = cv2.normalize(cv2.GaussianBlur(background, (0, 0), 1.5), None, 0, 255, cv2.NORM_MINMAX)
    texture = rng.integers(0, 256, (12, 14, 3), np.uint8)
    # Joint 0 moves the bar 2 px a frame (J = 200 px/rad along u); joint 1, still now, would move
    # it too: the part of J that the frame's dq does not excite.
    est = DenseJacobianEstimator(H, W, 2)
    dq = np.array([0.01, 0.0], np.float32)
    left = 4
    est.J[10:22, left : left + 14, 0] = (200.0, 150.0)
    est.evidence[10:22, left : left + 14] = est.evidence_max

    def frame(left, k=0):
        shift = k % 2 if sway else 0
        image = background[shift : shift + H].copy()
        image[10:22, left : left + 14] = texture  # the bar's texture moves with it
        return image

    previous = frame(left)
    for k in range(1, frames + 1):
        left += 2
        current = frame(left, k)
        flow = np.zeros((H, W, 2), np.float32)
        flow[10:22, left - smear : left + 14, 0] = 2.0
        mask = unsourced(to_grey(previous), to_grey(current), flow, stayed=stayed) if source_test else None
        est.step(flow, dq, mask)
        previous = current
    bar = np.zeros((H, W), bool)
    bar[10:22, left : left + 14] = True
    wake = np.zeros((H, W), bool)
    wake[10:22, left - smear : left - 1] = True
    return est.evidence, bar, wake


def test_the_source_test_keeps_the_wake_behind_a_limb_off_the_record():
    """DIS fills the strip a limb uncovers with the limb's motion. Without the source test the
    estimator carries the limb's J and record along that flow into each next strip: a wake of
    the limb's record travels over the background with it, and leaves what it passed over
    labelled where the arm stops. With it, the smeared flow's sources are background that did
    not change, and the wake has no record. The bar keeps its own either way."""
    evidence, bar, wake = _wake_scene(source_test=False)
    assert evidence[wake].min() > 20
    assert evidence[bar].min() == pytest.approx(30.0)
    evidence, bar, wake = _wake_scene(source_test=True)
    assert evidence[wake].max() <= 0
    assert evidence[bar].min() == pytest.approx(30.0)


def test_the_relative_bound_keeps_a_wake_over_a_swaying_background_off_the_record():
    """Behind the arm sits a person who sways: the content at the smeared flow's sources changes
    by more than SOURCE_STILL, and the absolute rule leaves the wake its record. Its change is
    still smaller than what the smeared flow's warp leaves unexplained, so with the relative
    bound the wake holds at most a frame's gain, (2 px)^2, where a frame's test missed it; the
    bar keeps its own record either way."""
    evidence, bar, wake = _wake_scene(source_test=True, sway=True)
    assert np.median(evidence[wake]) == pytest.approx(30.0)  # most of the wake: a full record
    assert evidence[bar].min() == pytest.approx(30.0)
    evidence, bar, wake = _wake_scene(source_test=True, sway=True, stayed=1.0)
    assert np.median(evidence[wake]) <= 0 and evidence[wake].max() <= 4.0 + 1e-3
    assert evidence[bar].min() == pytest.approx(30.0)


def test_the_source_test_marks_flow_from_content_that_stayed():
    """The mask against the rule written out: a flow of at least SOURCE_MIN_PX whose source's
    3 x 3 change is at most SOURCE_STILL grey levels where its texture would have changed by
    SOURCE_TEXTURE had it moved. A limb's own flow (its source changed), still pixels (no flow)
    and flow from a flat surface (no texture to show a motion) pass."""
    import cv2

    from dije_gym.flow import SOURCE_MIN_PX, SOURCE_STILL, SOURCE_TEXTURE, unsourced

    rng = np.random.default_rng(1)
    previous = rng.integers(0, 256, (H, W), np.uint8)
    previous[30:46, 30:60] = 128  # a flat patch
    current = previous.copy()
    current[10:22, 30:44] = previous[10:22, 28:42]  # a bar moved 2 px right
    flow = np.zeros((H, W, 2), np.float32)
    flow[10:22, 24:44, 0] = 2.0  # the bar's motion, and smeared over 6 px of background behind
    flow[30:40, 5:15] = (0.3, 0.2)  # below SOURCE_MIN_PX
    flow[34:42, 40:50, 1] = 2.0  # flow from the flat patch, which did not change either
    mask = unsourced(previous, current, flow)
    box = (3, 3)
    change = cv2.blur(cv2.absdiff(current, previous).astype(np.float32), box)
    slope = np.hypot(cv2.Sobel(previous, cv2.CV_32F, 1, 0), cv2.Sobel(previous, cv2.CV_32F, 0, 1)) / 8
    slope = cv2.blur(slope, box)
    rows, cols = np.indices((H, W))
    src = (
        np.clip(rows - flow[..., 1].round().astype(int), 0, H - 1),
        np.clip(cols - flow[..., 0].round().astype(int), 0, W - 1),
    )
    speed = np.hypot(flow[..., 0], flow[..., 1])
    expected = (
        (speed >= SOURCE_MIN_PX) & (change[src] <= SOURCE_STILL) & (slope[src] * speed >= SOURCE_TEXTURE)
    )
    np.testing.assert_array_equal(mask, expected)
    # the smear whose sources are still background (and the bar's first column, whose source's
    # window is unchanged too), nothing else: not the bar, not the slow flow, not the flat patch
    assert mask[10:22, 24:31].all() and mask.sum() == 12 * 7


def test_the_source_test_runs_by_default_at_every_scale(make_reach):
    from dije_gym.flow import make_flow

    env = make_reach()
    obs, _ = env.reset(seed=0)
    first = obs["image"]
    obs, *_ = env.step(env.action_space.sample())
    on, off, coarse = make_flow("dis"), make_flow("dis", source_test=False), make_flow("dis", scale=2)
    on(first, obs["image"])
    off(first, obs["image"])
    coarse(*(downsample_image(to_grey(f), 2) for f in (first, obs["image"])))
    assert on.unsourced.shape == first.shape[:2] and on.unsourced.dtype == bool
    assert off.unsourced is None and coarse.unsourced.shape == (120, 160)
    assert not make_flow("dis", scale=2, still_test=False, refute_box=0).source_test
    # its relative bound at the camera's pixels, where it was measured; off on coarser grids
    assert on.source_stayed == 1.0 and coarse.source_stayed == 0.0
    assert make_flow("dis", scale=2, source_stayed=0.5).source_stayed == 0.5


def test_unsourced_pixels_end_the_step_without_a_positive_record():
    """Only the record changes, only where the mask is set, as the numpy reference says; a
    bad mask raises before any state changes."""
    from dije_gym.estimator_reference import reference_step_for

    rng = np.random.default_rng(2)
    est = DenseJacobianEstimator(6, 8, 2)
    est.J[...] = rng.normal(0, 100, est.J.shape)
    est.evidence[...] = rng.uniform(-30, 30, est.evidence.shape)
    other = DenseJacobianEstimator(6, 8, 2)
    other.load_state_dict(est.state_dict())
    state = est.state_dict()
    flow = rng.normal(0, 1, (6, 8, 2)).astype(np.float32)
    dq = np.array([0.01, -0.02], np.float32)
    mask = rng.random((6, 8)) < 0.5
    with pytest.raises(ValueError, match="unsourced must be a bool mask of shape"):
        est.step(flow, dq, mask.astype(np.uint8))
    with pytest.raises(ValueError, match="unsourced must be a bool mask of shape"):
        est.step(flow, dq, mask[:5])
    np.testing.assert_array_equal(est.evidence, state["evidence"])  # nothing changed
    est.step(flow, dq, mask)
    other.step(flow, dq)
    np.testing.assert_array_equal(est.J, other.J)
    np.testing.assert_array_equal(est.p, other.p)
    np.testing.assert_array_equal(est.evidence[~mask], other.evidence[~mask])
    np.testing.assert_array_equal(est.evidence[mask], np.minimum(other.evidence[mask], 0))
    assert (other.evidence[mask] > 0).any()
    *_, evidence = reference_step_for(est, state["J"], state["p"], flow, dq, state["evidence"], None, mask)
    np.testing.assert_allclose(est.evidence, evidence, atol=1e-3)


def test_evaluation_evidence_needs_the_evidence():
    rec = SelfRecognizer(seed=0)
    with pytest.raises(ValueError, match="evidence"):
        rec.update(np.zeros((4, 4, 2, 2), np.float32))


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_motion_families_are_seeded_and_keep_to_the_joint_limits(make_reach, name):
    import dije_gym

    env = make_reach(distractor="none")
    if name == "servo":
        env = dije_gym.DIJEWrapper(env, flow="dis_ultrafast")

    def actions(seed):
        obs, _ = env.reset(seed=0)
        policy = make_motion(name, env, seed)
        out = []
        for _ in range(40):
            a = policy.act(obs)
            assert env.action_space.contains(a)
            obs, *_ = env.step(a)
            out.append(a)
        return np.array(out)

    np.testing.assert_array_equal(actions(3), actions(3))
    if name != "servo":  # the servo explores from J = 0 with its own seed, then servos
        assert not np.array_equal(actions(3), actions(4))


def test_steps_move_one_joint_at_a_time_and_pausego_holds_still(make_reach):
    env = make_reach(distractor="none")
    obs, _ = env.reset(seed=0)
    steps = make_motion("steps", env, 80)  # seed 80 met its spread's bound at a segment's start
    moved, angles = [], [obs["joint_pos"]]
    for _ in range(300):
        a = steps.act(obs)
        assert np.count_nonzero(a) == 1 and np.isclose(np.abs(a).max(), 0.4)
        moved.append(int(np.flatnonzero(a)[0]))
        obs, *_ = env.step(a)
        angles.append(obs["joint_pos"])
    assert all(len(set(moved[k : k + 30])) == 1 for k in range(0, 300, 30))  # a joint a segment
    assert len(set(moved)) > 1
    # every segment moves its joint (a turn at the bound tested both ways flipped every frame)
    travel = [np.ptp(np.array(angles[k : k + 31])[:, moved[k]]) for k in range(0, 300, 30)]
    assert min(travel) > 0.1, travel
    obs, _ = env.reset(seed=0)
    pausego = make_motion("pausego", env, 1, move=5, hold=7)
    actions = []
    for _ in range(24):
        actions.append(pausego.act(obs))
        obs, *_ = env.step(actions[-1])
    moving = [bool(np.any(a)) for a in actions]
    assert moving == ([True] * 5 + [False] * 7) * 2


def test_unknown_motion_and_bad_parameters_raise(make_reach):
    env = make_reach()
    with pytest.raises(ValueError, match="unknown motion"):
        make_motion("nosuch", env)
    with pytest.raises(ValueError, match="bad parameters"):
        make_motion("sines", env, 0, nosuch=1)
    with pytest.raises(ValueError, match="cannot load"):
        make_motion("nosuch_module_xyz:factory", env)
    assert make_motion("dije_gym.baselines.controllers.motions:OUMotion", env, 0).sigma > 0


# Loose floors (regression guards, not the benchmark's targets): 4 s with exact flow, the
# walking person, metrics over the last 2 s of motion, then 1 s still.
FLOORS = {
    "babble": (0.3, 0.6),
    "sines": (0.3, 0.6),
    "ou": (0.3, 0.6),
    "servo": (0.6, 0.5),
    "fast": (0.6, 0.3),
    # one joint at a time: the other columns of J are learnt a second apart
    "steps": (0.6, 0.5),
    "pausego": (0.4, 0.6),
    "random": (0.3, 0.6),
}


@pytest.mark.parametrize("motion", sorted(FLOORS))
def test_a_short_episode_of_each_motion_family(motion):
    result = estimator_episode(
        0, "walk", motion, seconds=4.0, still_seconds=1.0, flows=("gt",), configs=("dije",)
    )
    again = estimator_episode(
        0, "walk", motion, seconds=4.0, still_seconds=1.0, flows=("gt",), configs=("dije",)
    )
    # same seed, same numbers (NaN where a metric is undefined on a frame, in the same places)
    assert json.dumps(result["series"]) == json.dumps(again["series"])
    (row,) = summarize([result], measure_from=2.0)
    max_error, min_iou = FLOORS[motion]
    assert row["j_error"][0] < max_error
    assert row["iou"][0] > min_iou
    assert row["leak"][0] < 0.2
    # the label stays when the arm stops: the second still against the last second of motion
    assert row["still_dip"][0] < 0.1 and row["still_drop"][0] < 0.1, row


def test_the_servos_dither_lets_the_estimate_learn_every_direction_of_J():
    """Reaching alone moves the arm along the direction that brings the point to the target;
    J's other directions keep what the exploration taught while the posture changes. With
    exact flow (the estimator's own error only), the dither cuts the J error a lot."""
    errors = {}
    for excitation in (0.0, None):
        kwargs = {} if excitation is None else {"excitation": excitation}
        result = estimator_episode(
            5,
            "walk",
            "servo",
            seconds=12.0,
            still_seconds=0.0,
            flows=("gt",),
            configs=("dije",),
            motion_kwargs=kwargs,
        )
        (row,) = summarize([result], measure_from=6.0)
        errors[excitation] = row["j_error"][0]
    assert errors[None] < 0.2 and errors[None] < 0.6 * errors[0.0], errors
