"""DenseJacobianEstimator: against the numpy reference, the paper's equations, robustness."""

import cv2
import numpy as np
import pytest

from conftest import rollout
from dije_gym.estimator import ENTERING, TRANSPORTS, DenseJacobianEstimator
from dije_gym.estimator_reference import bilinear, reference_step_for
from dije_gym.flow import make_flow


def smooth_field(rng, shape, scale):
    """A band-limited random field (H, W, C): a Jacobian-like image of smooth limbs."""
    height, width, channels = shape
    coarse = rng.normal(0, 1, (height // 8 + 1, width // 8 + 1, channels)).astype(np.float32)
    return scale * cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC).reshape(shape)


def _close(actual, desired, atol, ties):
    if not ties:
        np.testing.assert_allclose(actual, desired, rtol=0, atol=atol)
        return
    # The hybrid transport picks one of three sources by a score: where two score alike,
    # float32 and float64 may pick differently (an honest tie); all but those must agree.
    off = np.abs(actual - desired) > atol
    assert off.reshape(off.shape[0], off.shape[1], -1).any(axis=-1).mean() < 1e-3


def assert_matches_reference(est, J0, p0, flow, dq, ties=False):
    rng = np.random.default_rng(1)
    e0 = rng.uniform(est.lowest_record, est.evidence_max, J0.shape[:2]).astype(np.float32)
    prev = rng.normal(0, 2, J0.shape[:2] + (2,)).astype(np.float32)  # the last frame's flow
    est.J[...] = J0
    est.p[...] = p0
    est.evidence[...] = e0
    est.flow_prev[...] = prev
    est.step(flow, dq)
    J_ref, p_ref, innovation_ref, evidence_ref = reference_step_for(est, J0, p0, flow, dq, e0, prev)
    _close(est.evidence, evidence_ref, 1e-4 * est.evidence_max, ties)
    _close(est.J, J_ref, 1e-5 * np.abs(J_ref).max(), ties)
    _close(est.p, p_ref, 1e-5 * np.abs(p_ref).max(), ties)
    scale = max(np.abs(innovation_ref).max(), np.abs(np.nan_to_num(flow, posinf=0, neginf=0)).max(), 1e-6)
    _close(est.innovation, innovation_ref, 1e-5 * scale, ties)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("transport_p", [True, False])
def test_fast_step_matches_the_reference_on_random_inputs(transport, transport_p, seed):
    rng = np.random.default_rng(seed)
    height, width, nj = 48, 64, 3
    decay = 0.3 if seed % 2 else 0.0  # the decaying record, on half the draws
    entering = ENTERING[seed // 2]  # each border rule on half the draws
    est = DenseJacobianEstimator(
        height,
        width,
        nj,
        transport=transport,
        transport_p=transport_p,
        evidence_decay=decay,
        entering=entering,
        refuted_evidence=10.0 if seed in (1, 2) else 0.0,  # and the refuted record's rule
        contradicted_evidence=300.0 if seed in (0, 1) else 0.0,  # and the contradicted one's,
        contradicted_motion=0.25 if seed == 1 else 1.0,  # from a smaller motion on one draw
        carry_deficit=seed not in (2, 3),  # a leading edge's record without its deficit
    )
    J0 = smooth_field(rng, (height, width, 2 * nj), 300).reshape(height, width, 2, nj)
    p0 = rng.uniform(1.0, 2e4, (height, width, nj)).astype(np.float32)
    # Flow of a few px that varies by < 1 px/px: where the fixed-point iteration contracts (in
    # a non-contracting one rounding differences grow, and neither result is the warp).
    dq = rng.normal(0, 0.004 if transport in ("fixed_point", "hybrid") else 0.02, nj).astype(np.float32)
    flow = (J0 @ dq + rng.normal(0, 0.5, (height, width, 2))).astype(np.float32)
    flow[3, 4] = np.nan  # skipped
    flow[10, 10, 1] = 1e6  # longer than the diagonal: skipped
    assert_matches_reference(est, J0, p0, flow, dq)
    np.testing.assert_array_equal(est.J[3, 4], J0[3, 4])
    np.testing.assert_array_equal(est.p[10, 10], p0[10, 10])


@pytest.mark.parametrize("transport", ["hybrid", "predicted"])
def test_a_limb_entering_across_the_image_edge_keeps_its_jacobian_and_record(transport):
    # The lower half of the view is a limb with a learned J moving up 3 px a frame: its next
    # rows come from below the image. Kept, they hold the limb's J and record; with the
    # paper's rule they read J = 0 outside and start over with no record.
    height, width, nj = 32, 40, 2
    J_limb = np.array([[0.0, 100.0], [-300.0, 50.0]], np.float32)  # px/rad
    dq = np.array([0.01, 0.0], np.float32)  # J dq = (0, -3) px: upwards
    limb = np.zeros((height, width), bool)
    limb[height // 2 :] = True
    flow = np.where(limb[..., None], J_limb @ dq, 0.0).astype(np.float32)
    results = {}
    for entering in ENTERING:
        est = DenseJacobianEstimator(height, width, nj, transport=transport, entering=entering)
        est.J[limb] = J_limb
        est.p[limb] = 100.0
        est.evidence[limb] = 20.0
        est.step(flow, dq)
        results[entering] = (est.J[-3:].copy(), est.evidence[-3:].copy(), est.J[-6:-3].copy())
    J_kept, evidence_kept, J_inside = results["keep"]
    np.testing.assert_allclose(J_kept, np.broadcast_to(J_limb, J_kept.shape), atol=1e-3)
    assert np.all(evidence_kept >= 20.0)
    J_prior, evidence_prior, _ = results["prior"]
    assert np.all(np.abs(J_prior[..., 0, 1] - J_limb[0, 1]) > 50)  # the unexcited column is lost
    assert np.all(evidence_prior <= 0.0)
    # Rows whose source is inside the image are transported alike by both rules.
    np.testing.assert_allclose(J_inside, results["prior"][2], atol=1e-4)


@pytest.mark.parametrize("moved_before", [False, True])
@pytest.mark.parametrize("carry_deficit", [True, False])
def test_a_leading_edge_carries_its_sources_deficit_only_when_asked(carry_deficit, moved_before):
    # A limb (x >= 20) with a learned J moves left 2 px a frame over background; the strip at
    # its leading edge (x = 20, 21) lost its record, as a strip the edge covered a frame before
    # does. The pixels the edge covers now (x = 18, 19) take the limb's J through the observed
    # flow and their record from that strip: its deficit, or none where the content is new
    # there (the pixels did not move so the frame before); the limb's motion then adds
    # |J dq|^2 = 4 px^2. A contradicted record (below -evidence_max) keeps its depth either way.
    height, width, nj = 16, 40, 2
    J_limb = np.array([[-200.0, 50.0], [0.0, 80.0]], np.float32)
    dq = np.array([0.01, 0.0], np.float32)  # J dq = (-2, 0) px
    limb = np.zeros((height, width), bool)
    limb[:, 20:] = True
    flow = np.zeros((height, width, 2), np.float32)
    flow[:, 18:] = J_limb @ dq
    covered = {}
    for strip in (-20.0, -200.0):
        est = DenseJacobianEstimator(height, width, nj, carry_deficit=carry_deficit)
        est.J[limb] = J_limb
        est.p[limb] = 100.0
        est.evidence[...] = -25.0  # the background's
        est.evidence[limb] = 20.0
        est.evidence[:, 20:22] = strip
        if moved_before:  # the same motion there a frame ago: a moving inside, not new content
            est.flow_prev[:, 18:20] = flow[:, 18:20]
        est.step(flow, dq)
        np.testing.assert_allclose(est.J[:, 18:20], np.broadcast_to(J_limb, (height, 2, 2, nj)), atol=1e-3)
        covered[strip] = est.evidence[:, 18:20]
    expected = 4.0 if not carry_deficit and not moved_before else -16.0
    np.testing.assert_allclose(covered[-20.0], expected, atol=1e-3)
    np.testing.assert_allclose(covered[-200.0], -196.0, atol=1e-3)


def test_an_unknown_entering_rule_is_refused():
    with pytest.raises(ValueError, match="unknown entering 'zero'; valid: keep, prior"):
        DenseJacobianEstimator(8, 8, 2, entering="zero")


@pytest.mark.parametrize("iterations", [2, 3])
def test_fixed_point_iterations_match_the_reference(iterations):
    rng = np.random.default_rng(iterations)
    height, width, nj = 32, 48, 4
    est = DenseJacobianEstimator(height, width, nj, fixed_point_iterations=iterations)
    J0 = smooth_field(rng, (height, width, 2 * nj), 300).reshape(height, width, 2, nj)
    p0 = rng.uniform(1.0, 2e4, (height, width, nj)).astype(np.float32)
    dq = rng.normal(0, 0.004, nj).astype(np.float32)
    flow = (J0 @ dq + rng.normal(0, 0.5, (height, width, 2))).astype(np.float32)
    assert_matches_reference(est, J0, p0, flow, dq)


@pytest.mark.parametrize("nj", [1, 7, 14])
@pytest.mark.parametrize("transport", ["predicted", "fixed_point", "hybrid"])
def test_fast_step_matches_the_reference_for_any_joint_count(transport, nj):
    """The kernel is compiled per joint count and gathers runs of four values: whole runs, a
    remainder, and both (J has 2 Nj values a pixel, p Nj)."""
    rng = np.random.default_rng(nj)
    height, width = 24, 40
    est = DenseJacobianEstimator(height, width, nj, transport=transport)
    J0 = smooth_field(rng, (height, width, 2 * nj), 300).reshape(height, width, 2, nj)
    p0 = rng.uniform(1.0, 2e4, (height, width, nj)).astype(np.float32)
    dq = rng.normal(0, 0.004 / np.sqrt(nj), nj).astype(np.float32)
    flow = (J0 @ dq + rng.normal(0, 0.5, (height, width, 2))).astype(np.float32)
    assert_matches_reference(est, J0, p0, flow, dq)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_fast_step_matches_the_reference_on_recorded_env_frames(make_reach, transport):
    env = make_reach(distractor="walk")
    flow_fn = make_flow("dis_fast")
    est = DenseJacobianEstimator(240, 320, 4, transport=transport)
    frames = rollout(env, seed=0, steps=25)
    for prev, obs in zip(frames[:-1], frames[1:], strict=True):
        flow = flow_fn(prev["image"], obs["image"])
        J0, p0 = est.J.copy(), est.p.copy()
        est.step(flow, obs["joint_delta"])
    assert np.abs(J0).max() > 10  # it learned something: a meaningful comparison
    assert_matches_reference(est, J0, p0, flow, frames[-1]["joint_delta"], ties=transport == "hybrid")


def test_update_is_the_papers_kalman_filter_at_one_pixel():
    """Equations (6)-(7) by hand for a 1x1 image with no transport."""
    est = DenseJacobianEstimator(1, 1, 2, transport="none", q=2.0, r=0.5, p0=100.0)
    est.J[0, 0] = [[1.0, 2.0], [3.0, 4.0]]
    est.p[0, 0] = [10.0, 20.0]
    dq = np.array([0.1, -0.2], np.float32)
    u = np.array([[[0.7, -0.1]]], np.float32)
    p_pred = np.array([12.0, 22.0])
    J_pred = np.array([[1.0, 2.0], [3.0, 4.0]])
    denom = p_pred @ dq.astype(float) ** 2 + 0.5
    J_expected = J_pred + np.outer(u[0, 0] - J_pred @ dq, p_pred * dq) / denom
    p_expected = p_pred * (1 - p_pred * dq.astype(float) ** 2 / denom)
    est.step(u, dq)
    np.testing.assert_allclose(est.J[0, 0], J_expected, rtol=1e-6)
    np.testing.assert_allclose(est.p[0, 0], p_expected, rtol=1e-6)


def test_a_constant_jacobian_is_learned_and_transported_with_the_content():
    """A textured square moving with a known J: the estimate converges to it and stays on it."""
    height, width, nj = 60, 80, 2
    J_true = np.array([[40.0, -10.0], [5.0, 30.0]], np.float32)
    rng = np.random.default_rng(0)
    est = DenseJacobianEstimator(height, width, nj, transport="fixed_point")
    centre = np.array([40.0, 30.0])
    for _ in range(200):
        dq = rng.uniform(-0.03, 0.03, nj).astype(np.float32)
        shift = J_true @ dq
        centre = np.clip(centre + shift, 15, [width - 16, height - 16])
        flow = np.zeros((height, width, 2), np.float32)
        y, x = np.mgrid[0:height, 0:width]
        inside = (np.abs(x - centre[0]) < 10) & (np.abs(y - centre[1]) < 10)
        flow[inside] = shift
        est.step(flow, dq)
    y, x = np.mgrid[0:height, 0:width]
    core = (np.abs(x - centre[0]) < 6) & (np.abs(y - centre[1]) < 6)
    err = np.linalg.norm(est.J[core] - J_true, axis=(1, 2)) / np.linalg.norm(J_true)
    assert np.median(err) < 0.05
    far = (np.abs(x - centre[0]) > 20) | (np.abs(y - centre[1]) > 20)
    assert np.median(np.linalg.norm(est.J[far], axis=(1, 2))) < 0.05 * np.linalg.norm(J_true)


def test_p_stays_bounded_while_the_robot_stands_still():
    est = DenseJacobianEstimator(8, 8, 3, q=50.0, p0=1e3, p_max=2e3)
    for _ in range(100):
        est.step(np.zeros((8, 8, 2), np.float32), np.zeros(3, np.float32))
    assert est.p.max() == pytest.approx(2e3)
    np.testing.assert_array_equal(est.J, 0)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_non_finite_state_written_by_hand_keeps_the_gathers_in_bounds(transport):
    """J is assignable in place: NaN and inf there make NaN shifts, which the kernel must park
    (outside the image, or in the fixed-point padding) rather than turn into wild indices."""
    est, twin = (DenseJacobianEstimator(24, 32, 3, transport=transport) for _ in range(2))
    est.J[2:5, 3:9] = np.nan
    est.J[7, 10] = np.inf
    est.J[8, 1] = 1e38
    flow = np.full((24, 32, 2), 0.5, np.float32)
    for _ in range(3):
        for e in (est, twin):  # the twin without the bad values
            e.step(flow, np.array([0.02, -0.01, 0.03], np.float32))
    # Rows 7 px and more from every bad pixel read none of them in 3 steps of < 1 px: the same
    # bits as without them (a wild index would read or write elsewhere, or crash).
    np.testing.assert_array_equal(est.J[15:], twin.J[15:])
    np.testing.assert_array_equal(est.p[15:], twin.p[15:])
    np.testing.assert_array_equal(est.evidence[15:], twin.evidence[15:])
    assert np.isfinite(est.J[15:]).all() and np.abs(est.J[15:]).max() > 0


def test_100000_steps_of_zero_tiny_huge_and_non_finite_inputs():
    rng = np.random.default_rng(0)
    est = DenseJacobianEstimator(6, 8, 4, transport="fixed_point", p_max=1e6)
    kinds = ("zero", "tiny", "huge", "nonfinite", "normal")
    for k in range(100_000):
        kind = kinds[k % len(kinds)]
        if kind == "zero":
            flow, dq = np.zeros((6, 8, 2)), np.zeros(4)
        elif kind == "tiny":
            flow, dq = rng.normal(0, 1e-30, (6, 8, 2)), rng.normal(0, 1e-30, 4)
        elif kind == "huge":
            flow, dq = rng.normal(0, 1e30, (6, 8, 2)), rng.uniform(-10, 10, 4)
        elif kind == "nonfinite":
            flow = rng.choice([np.nan, np.inf, -np.inf, 1.0], (6, 8, 2))
            dq = rng.normal(0, 0.1, 4)
        else:
            flow, dq = rng.normal(0, 5, (6, 8, 2)), rng.normal(0, 0.05, 4)
        est.step(flow.astype(np.float32), dq.astype(np.float32))
        if k % 997 == 0:
            assert np.all(np.isfinite(est.J)) and np.all(np.isfinite(est.p))
            assert est.p.min() >= 0 and est.p.max() <= 1e6
    assert np.all(np.isfinite(est.J)) and np.all(np.isfinite(est.p))


@pytest.mark.parametrize(
    "flow, dq, match",
    [
        (np.zeros((8, 8, 2), np.float32), np.zeros(3, np.float32), r"flow must have shape \(6, 8, 2\)"),
        (np.zeros((6, 8, 2), np.int32), np.zeros(3, np.float32), "flow must be a float array"),
        (np.zeros((6, 8, 2), np.float32), np.zeros(4, np.float32), r"dq must have shape \(3,\)"),
        (np.zeros((6, 8, 2), np.float32), np.array([0, np.nan, 0], np.float32), "dq must be finite"),
        (np.zeros((6, 8, 2), np.float32), np.array([0, 1e3, 0], np.float32), "within"),
        (np.zeros((6, 8, 2), np.float32), np.array(["a", "b", "c"]), "dq must be a real array"),
    ],
)
def test_bad_step_inputs_raise_and_leave_the_state(flow, dq, match):
    est = DenseJacobianEstimator(6, 8, 3)
    est.J[...] = 1.0
    with pytest.raises(ValueError, match=match):
        est.step(flow, dq)
    np.testing.assert_array_equal(est.J, 1.0)
    assert est.frames == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"height": 0}, "height"),
        ({"width": 2.5}, "width"),
        ({"n_joints": 0}, "n_joints"),
        ({"transport": "warp"}, "fixed_point, predicted, observed, none"),
        ({"q": -1}, "q must be"),
        ({"r": 0}, "r must be"),
        ({"p0": float("inf")}, "p0 must be"),
        ({"p_max": 10.0, "p0": 100.0}, "p_max"),
        ({"evidence_decay": -0.1}, "evidence_decay must be"),
        ({"evidence_decay": float("nan")}, "evidence_decay must be"),
        ({"height": 5000, "width": 5000}, "exceeds"),
        ({"contradicted_evidence": 10.0}, r"contradicted_evidence \(10.0\) must be 0 \(off\) or at least"),
        ({"contradicted_evidence": -1.0}, "contradicted_evidence must be"),
        ({"contradicted_motion": 0.0}, r"contradicted_motion must be a finite number > 0.0 \(px\^2\)"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    args = {"height": 6, "width": 8, "n_joints": 3, **kwargs}
    with pytest.raises(ValueError, match=match):
        DenseJacobianEstimator(**args)


def test_state_save_load_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    est = DenseJacobianEstimator(6, 8, 2)
    for _ in range(5):
        est.step(rng.normal(0, 1, (6, 8, 2)).astype(np.float32), rng.normal(0, 0.1, 2))
    np.savez(tmp_path / "state.npz", **est.state_dict())
    other = DenseJacobianEstimator(6, 8, 2)
    other.load_state_dict(dict(np.load(tmp_path / "state.npz")))
    np.testing.assert_array_equal(other.J, est.J)
    np.testing.assert_array_equal(other.p, est.p)
    np.testing.assert_array_equal(other.evidence, est.evidence)
    assert other.frames == 5
    flow, dq = rng.normal(0, 1, (6, 8, 2)).astype(np.float32), rng.normal(0, 0.1, 2)
    np.testing.assert_array_equal(other.step(flow, dq), est.step(flow, dq))
    with pytest.raises(ValueError, match="does not fit"):
        DenseJacobianEstimator(6, 9, 2).load_state_dict(est.state_dict())
    with pytest.raises(ValueError, match="p_max"):
        other.load_state_dict({**est.state_dict(), "p": np.full_like(est.p, 2 * est.p_max)})
    with pytest.raises(ValueError, match="evidence"):
        other.load_state_dict({**est.state_dict(), "evidence": np.zeros((2, 2))})
    # Checked as the estimator holds it (float32: 1e39 is inf), and all before any is set.
    with pytest.raises(ValueError, match="finite"):
        other.load_state_dict({**est.state_dict(), "J": np.full(est.J.shape, 1e39)})
    with pytest.raises(ValueError, match="flow_prev must be finite"):
        other.load_state_dict({**est.state_dict(), "flow_prev": np.full(est.flow_prev.shape, 1e39)})
    for frames in ("x", -5):
        with pytest.raises(ValueError, match="frames must be an int >= 0"):
            other.load_state_dict({**est.state_dict(), "J": np.zeros_like(est.J), "frames": frames})
    np.testing.assert_array_equal(other.J, est.J)
    est.reset()
    assert not est.J.any() and np.all(est.p == est.p0)


def test_reference_bilinear_interpolates_exactly():
    field = np.arange(12, dtype=float).reshape(3, 4, 1)
    out = bilinear(field, np.array([1.5, -1.0, 3.0]), np.array([0.5, 0.0, 2.0]), outside=-7.0)
    np.testing.assert_allclose(out[:, 0], [(1 + 2 + 5 + 6) / 4, -7.0, 11.0])


def test_predict_flow_is_j_times_dq():
    rng = np.random.default_rng(0)
    est = DenseJacobianEstimator(6, 8, 3)
    est.J[...] = rng.normal(0, 100, est.J.shape)
    dq = rng.normal(0, 0.01, 3).astype(np.float32)
    np.testing.assert_allclose(est.predict_flow(dq), est.J @ dq, rtol=1e-5, atol=1e-4)
    with pytest.raises(ValueError, match="dq must have shape"):
        est.predict_flow(np.zeros(2))
    for bad in ([np.nan, 0, 0], [1e30, 0, 0]):
        with pytest.raises(ValueError, match="dq must be finite and within"):
            est.predict_flow(np.array(bad))


def _random_covariances(rng, height, width, nj):
    """(H, W, Nj, Nj) float32 symmetric positive definite, diagonals ~1e3-1e4 (px/rad)^2."""
    A = rng.normal(0, 1, (height, width, nj, nj))
    return (A @ np.swapaxes(A, -1, -2) * 3000 + 500 * np.eye(nj)).astype(np.float32)


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("transport_p", [True, False])
def test_full_covariance_step_matches_the_reference(transport, transport_p):
    rng = np.random.default_rng(7)
    height, width, nj = 48, 64, 3
    est = DenseJacobianEstimator(
        height, width, nj, transport=transport, transport_p=transport_p, covariance="full"
    )
    J0 = smooth_field(rng, (height, width, 2 * nj), 300).reshape(height, width, 2, nj)
    P0 = _random_covariances(rng, height, width, nj)
    P0[5, 6] *= 40  # a diagonal beyond p_max, scaled back by the update
    dq = rng.normal(0, 0.004 if transport in ("fixed_point", "hybrid") else 0.02, nj).astype(np.float32)
    flow = (J0 @ dq + rng.normal(0, 0.5, (height, width, 2))).astype(np.float32)
    flow[3, 4] = np.nan  # skipped: J and P kept
    e0 = rng.uniform(est.lowest_record, est.evidence_max, (height, width)).astype(np.float32)
    est.J[...], est.P[...], est.evidence[...] = J0, P0, e0
    est.step(flow, dq)
    J_ref, P_ref, innovation_ref, evidence_ref = reference_step_for(est, J0, P0, flow, dq, e0)
    np.testing.assert_allclose(est.J, J_ref, rtol=0, atol=1e-5 * np.abs(J_ref).max())
    np.testing.assert_allclose(est.P, P_ref, rtol=0, atol=1e-5 * np.abs(P_ref).max())
    np.testing.assert_allclose(est.evidence, evidence_ref, rtol=0, atol=1e-4 * est.evidence_max)
    np.testing.assert_array_equal(est.p, np.diagonal(est.P, axis1=-2, axis2=-1))
    assert est.p.max() <= est.p_max * (1 + 1e-6)
    np.testing.assert_array_equal(est.P[3, 4], P0[3, 4])
    np.testing.assert_allclose(est.P, np.swapaxes(est.P, -1, -2), rtol=1e-5, atol=1e-2)  # stays symmetric


def test_full_covariance_is_the_diagonal_filter_when_p_is_diagonal_and_dq_moves_one_joint():
    """With P diagonal and dq along one joint, g g^T is diagonal too: both filters agree."""
    rng = np.random.default_rng(3)
    diagonal = DenseJacobianEstimator(12, 16, 3, transport="none")
    full = DenseJacobianEstimator(12, 16, 3, transport="none", covariance="full")
    J0 = rng.normal(0, 100, diagonal.J.shape).astype(np.float32)
    diagonal.J[...] = full.J[...] = J0
    flow = rng.normal(0, 1, (12, 16, 2)).astype(np.float32)
    dq = np.array([0.0, 0.02, 0.0], np.float32)
    np.testing.assert_allclose(full.step(flow, dq), diagonal.step(flow, dq), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(full.p, diagonal.p, rtol=1e-6)
    assert not np.any(full.P[..., 0, 1]) and not np.any(full.P[..., 1, 2])


def test_full_covariance_keeps_what_j_learnt_along_directions_dq_no_longer_takes():
    """A pixel whose dq turns slowly through the joint space (smooth motion): the diagonal
    filter corrects J along the whole dq and forgets the directions it learnt before; the full
    covariance corrects only what is new, so J converges about four times closer."""
    J_true = np.array([[120.0, -40.0, 60.0], [30.0, 90.0, -70.0]], np.float32)
    rng = np.random.default_rng(0)
    errors = {}
    for covariance in ("diagonal", "full"):
        est = DenseJacobianEstimator(1, 1, 3, transport="none", covariance=covariance)
        for k in range(150):
            t = k / 30.0
            dq = 0.01 * np.array([np.sin(0.7 * t), np.sin(1.1 * t + 1.0), np.sin(0.5 * t + 2.0)], np.float32)
            flow = (J_true @ dq + rng.normal(0, 0.1, 2)).astype(np.float32).reshape(1, 1, 2)
            est.step(flow, dq)
        errors[covariance] = np.linalg.norm(est.J[0, 0] - J_true) / np.linalg.norm(J_true)
    assert errors["full"] < 0.25  # 0.17 (five seconds of motion with 0.1 px of flow noise)
    assert errors["full"] < 0.4 * errors["diagonal"], errors  # 0.65


def test_full_covariance_state_and_its_errors(tmp_path):
    rng = np.random.default_rng(0)
    est = DenseJacobianEstimator(6, 8, 2, covariance="full")
    np.testing.assert_array_equal(est.P, np.broadcast_to(est.p0 * np.eye(2), est.P.shape))
    for _ in range(5):
        est.step(rng.normal(0, 1, (6, 8, 2)).astype(np.float32), rng.normal(0, 0.1, 2))
    assert np.abs(est.P[..., 0, 1]).max() > 1  # the joints' directions are correlated now
    np.savez(tmp_path / "state.npz", **est.state_dict())
    other = DenseJacobianEstimator(6, 8, 2, covariance="full")
    other.load_state_dict(dict(np.load(tmp_path / "state.npz")))
    np.testing.assert_array_equal(other.P, est.P)
    flow, dq = rng.normal(0, 1, (6, 8, 2)).astype(np.float32), rng.normal(0, 0.1, 2)
    np.testing.assert_array_equal(other.step(flow, dq), est.step(flow, dq))
    # a diagonal filter's state starts the full one from P = diag(p)
    diagonal = DenseJacobianEstimator(6, 8, 2)
    diagonal.p[...] = rng.uniform(10, 100, diagonal.p.shape)
    other.load_state_dict(diagonal.state_dict())
    np.testing.assert_array_equal(np.diagonal(other.P, axis1=-2, axis2=-1), diagonal.p)
    assert not other.P[..., 0, 1].any()
    with pytest.raises(ValueError, match="P must be finite of shape"):
        other.load_state_dict({**est.state_dict(), "P": np.zeros((6, 8, 3, 3))})
    with pytest.raises(ValueError, match="unknown covariance 'dense'; valid: diagonal, full"):
        DenseJacobianEstimator(6, 8, 2, covariance="dense")
    est.reset()
    np.testing.assert_array_equal(est.P, np.broadcast_to(est.p0 * np.eye(2), est.P.shape))
