"""The working resolution: grids, sampling at image points, and DIJEWrapper(scale=...)."""

import gymnasium as gym
import numpy as np
import pytest

import dije_gym
from dije_gym.baselines import MotorBabbling
from dije_gym.baselines.metrics import j_error, moving_mask
from dije_gym.estimator import DenseJacobianEstimator
from dije_gym.resolution import check_scale, downsample_flow, downsample_image, grid_kwargs, upsample
from dije_gym.self_recognition import SelfRecognizer
from dije_gym.tracking import sample


def test_valid_scales_divide_the_image_into_cells_of_16_px_or_more():
    assert check_scale(2, 240, 320) == 2 and check_scale(np.int64(5), 240, 320) == 5
    for bad in (0, 3, 7, 16, 2.0, True, "2"):
        with pytest.raises(ValueError, match="valid: 1, 2, 4, 5, 8, 10"):
            check_scale(bad, 240, 320)


def test_a_grid_field_sampled_at_an_image_point_is_exact_for_a_linear_field():
    # f(u, v) = 3 u - 2 v + 1 in image pixels, stored on 4 x 4 cells at the cells' centres
    cell = 4
    rows, cols = np.mgrid[0:30, 0:40]
    centres_u, centres_v = cell * cols + (cell - 1) / 2, cell * rows + (cell - 1) / 2
    grid = 3 * centres_u - 2 * centres_v + 1.0
    for u, v in [(10.0, 20.0), (57.3, 33.9), (101.5, 7.25)]:
        np.testing.assert_allclose(sample(grid, np.array([u, v]), cell), 3 * u - 2 * v + 1, rtol=1e-12)


def test_downsampling_averages_cells_and_upsampling_repeats_them():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (8, 12, 3), dtype=np.uint8)
    small = downsample_image(image, 2)
    np.testing.assert_allclose(small[1, 2], image[2:4, 4:6].reshape(-1, 3).mean(axis=0), atol=0.51)
    flow = rng.normal(size=(8, 12, 2)).astype(np.float32)
    flow[0, 0] = np.nan
    coarse = downsample_flow(flow, 2)
    np.testing.assert_allclose(coarse[1, 2], flow[2:4, 4:6].reshape(-1, 2).mean(axis=0) / 2, rtol=1e-6)
    assert np.isnan(coarse[0, 0]).all() and np.isfinite(coarse[0, 1]).all()
    big = upsample(coarse, 2)
    assert big.shape == flow.shape
    np.testing.assert_array_equal(big[2:4, 4:6], np.broadcast_to(coarse[1, 2], (2, 2, 2)))
    assert downsample_image(image, 1) is image and upsample(coarse, 1) is coarse


def _run(scale, flow, seed=1, steps=150):
    env = dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0", distractor="walk"), flow=flow, scale=scale, stride=8)
    obs, _ = env.reset(seed=seed)
    policy = MotorBabbling(env, seed=seed, spread=0.15, speed=0.3)  # the bench's babbling
    out = []
    for _ in range(steps):
        obs, *_ = env.step(policy.act(obs))
        assert env.observation_space.contains(obs)
        out.append(obs)
    return env, out


def test_at_scale_2_the_observation_is_in_image_pixels_and_matches_the_ground_truth():
    env, run = _run(2, "gt")
    obs, est = run[-1], env.estimator
    assert est.J.shape == (120, 160, 2, 4)
    assert obs["dense_jacobian"].shape == (30, 40, 2, 4) and obs["self_label"].shape == (240, 320)
    np.testing.assert_array_equal(obs["dense_jacobian"], est.J[::4, ::4] * 2)
    label = obs["self_label"]
    np.testing.assert_array_equal(label[0::2, 0::2], label[1::2, 1::2])  # one value a cell
    # J in image px/rad against the exact J, beside the camera-pixel pipeline's on the same
    # episode: J and J_self in wrong units would be 2x off
    full_env, full_run = _run(1, "gt")
    gt = env.unwrapped.ground_truth()
    moving = moving_mask(gt)
    error = j_error(upsample(est.J * 2, 2), gt.jacobian, moving)
    full_error = j_error(full_env.estimator.J, gt.jacobian, moving)
    assert error < 1.3 * full_error + 0.05, (error, full_error)
    truth = env.unwrapped.self_point_jacobian()
    error = np.linalg.norm(obs["J_self"] - truth) / np.linalg.norm(truth)
    full_error = np.linalg.norm(full_run[-1]["J_self"] - truth) / np.linalg.norm(truth)
    assert error < 1.3 * full_error + 0.05, (error, full_error)
    # J's variance in (image px/rad)^2 too: the grid's p alone would be 4x smaller
    ratio = obs["J_self_var"] / full_run[-1]["J_self_var"]
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    env.close()
    full_env.close()


def test_the_grid_filter_with_its_variances_over_s2_has_the_same_gains():
    """q, r, p0 and p_max divided by s^2 (``grid_kwargs``): the same J, p / s^2."""
    rng = np.random.default_rng(3)
    ests = [
        DenseJacobianEstimator(12, 16, 3, **kwargs)
        for kwargs in (
            {},
            grid_kwargs(DenseJacobianEstimator, {"q": 50}, 1),
            grid_kwargs(DenseJacobianEstimator, {}, 2),
        )
    ]
    for _ in range(20):
        flow = rng.normal(size=(12, 16, 2)).astype(np.float32)
        dq = rng.normal(scale=0.01, size=3)
        for est in ests:
            est.step(flow, dq)
    np.testing.assert_allclose(ests[2].J, ests[0].J, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(ests[2].p * 4, ests[0].p, rtol=1e-4)
    assert ests[1].q == 50.0 and not np.allclose(ests[1].J, ests[0].J)  # q matters: the test can fail
    assert grid_kwargs(DenseJacobianEstimator, {"q": "x"}, 2)["q"] == "x"  # for the estimator to reject
    # an int variance is a number of px^2, not a count: 50 / 4, not 50 // 4
    assert grid_kwargs(DenseJacobianEstimator, {"q": 50}, 2)["q"] == 12.5
    # k-means samples the same share of the image's pixels; a bad count stays for the recognizer
    assert grid_kwargs(SelfRecognizer, {}, 2)["sample"] == 5000
    assert grid_kwargs(SelfRecognizer, {"sample": 2.5}, 2)["sample"] == 2.5


def test_a_stride_must_be_a_multiple_of_the_scale():
    with pytest.raises(ValueError, match="multiple of scale"):
        dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0"), scale=2, stride=3)
    with pytest.raises(ValueError, match="valid: 1, 2, 4"):
        dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0"), scale=3)
