"""The ``dis_changed`` flow backend (``dije_gym.changed_dis``): OpenCV's lean DIS, searched only
where the frames changed."""

import cv2
import numpy as np
import pytest

from conftest import rollout
from dije_gym import LABEL_ROBOT
from dije_gym.changed_dis import BORDER, MAX_WIDTH, PATCH, ROW, ChangedDIS, _Level
from dije_gym.flow import make_flow, to_grey
from dije_gym.resolution import downsample_flow, downsample_image


def test_it_gives_opencvs_lean_dis_flow_on_rendered_frames(make_reach):
    """On the RL grid of Reach with the walking person under random actions, against OpenCV's
    DIS with the same settings (an independent implementation): nearly every cell within 0.1
    px of it, and the same end-point error on the moving robot against the exact flow."""
    env = make_reach(distractor="walk")
    frames = rollout(env, seed=3, steps=40)
    ours = make_flow("dis_changed", scale=2, guided=False)
    opencv = make_flow("dis_lean", scale=2, guided=False)
    rng = np.random.default_rng(0)
    close, ours_err, opencv_err = [], [], []
    for k in range(20, 40):
        previous, current = (downsample_image(to_grey(f["image"]), 2) for f in frames[k : k + 2])
        a, b = ours(previous, current), opencv(previous, current)
        close.append(np.mean(np.linalg.norm(a - b, axis=-1) <= 0.1))
    # against the exact flow, on a second episode
    obs, _ = env.reset(seed=5)
    previous = downsample_image(to_grey(obs["image"]), 2)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        current = downsample_image(to_grey(obs["image"]), 2)
        gt = env.unwrapped.ground_truth()
        truth = downsample_flow(np.where(gt.flow_valid[..., None], gt.flow, np.nan), 2)
        robot = downsample_image(((gt.labels == LABEL_ROBOT) & gt.flow_valid).astype(np.uint8), 2) == 1
        mask = robot & (np.linalg.norm(np.nan_to_num(truth), axis=-1) > 0.1)
        if mask.sum() > 50:
            for flow, errors in ((ours, ours_err), (opencv, opencv_err)):
                errors.append(np.median(np.linalg.norm(flow(previous, current)[mask] - truth[mask], axis=1)))
        previous = current
    assert np.median(close) > 0.99 and min(close) > 0.95, close
    assert len(ours_err) >= 10
    assert abs(np.median(ours_err) - np.median(opencv_err)) < 0.01, (
        np.median(ours_err),
        np.median(opencv_err),
    )
    assert np.median(ours_err) < 0.15  # grid px


def _textured(rng, shape):
    return cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 1.5)


def test_a_moved_square_gets_its_shift_and_the_unchanged_background_exactly_zero():
    rng = np.random.default_rng(1)
    background = _textured(rng, (120, 160))
    square = _textured(rng, (60, 60))
    shift = np.array([2.4, -1.6])  # px the square moves from I1 to I0

    def frame(offset):
        image = background.copy()
        warp = np.float32([[1, 0, 50 + offset[0]], [0, 1, 30 + offset[1]]])
        placed = cv2.warpAffine(square, warp, (160, 120), flags=cv2.INTER_LINEAR, borderValue=-1)
        inside = cv2.warpAffine(np.ones_like(square), warp, (160, 120), flags=cv2.INTER_NEAREST) > 0
        image[inside] = placed[inside]
        return np.clip(image, 0, 255).astype(np.uint8)

    I1, I0 = frame((0.0, 0.0)), frame(shift)
    dis = ChangedDIS()
    dis.setFinestScale(0)
    flow = dis.calc(I0, I1)  # at I0's pixels, towards I1: minus the shift
    interior = flow[45:80, 65:100].reshape(-1, 2)
    assert np.median(np.linalg.norm(interior + shift, axis=1)) < 0.15, np.median(interior, axis=0)
    changed = cv2.dilate(cv2.absdiff(I0, I1), np.ones((15, 15), np.uint8)) > 0
    assert changed.mean() < 0.5 and np.all(flow[~changed] == 0.0)


def test_it_is_a_flow_backend_with_opencvs_guided_run():
    flow = make_flow("dis_changed")
    assert isinstance(flow._dis, ChangedDIS) and flow._dis.getFinestScale() == 1
    assert make_flow("dis_changed", scale=2)._dis.getFinestScale() == 0
    assert isinstance(flow._guided_dis, cv2.DISOpticalFlow)
    assert (flow._guided_dis.getPatchStride(), flow._guided_dis.getGradientDescentIterations()) == (5, 12)
    assert flow._guided_dis.getVariationalRefinementIterations() == 0
    assert make_flow("dis_changed", dis_settings={"PatchStride": 6})._dis.getPatchStride() == 6


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"PatchSize": 6}, "dis_changed has PatchSize fixed at 8, got 6; its settings are FinestScale"),
        ({"UseSpatialPropagation": False}, "UseSpatialPropagation fixed at True"),
        ({"VariationalRefinementIterations": 2}, "VariationalRefinementIterations fixed at 0"),
    ],
)
def test_its_fixed_settings_raise(settings, message):
    with pytest.raises(ValueError, match=message):
        make_flow("dis_changed", dis_settings=settings)


def test_bad_frames_raise():
    dis = ChangedDIS()
    grey = np.zeros((120, 160), np.uint8)
    with pytest.raises(ValueError, match="takes no initial flow"):
        dis.calc(grey, grey, np.zeros((120, 160, 2), np.float32))
    with pytest.raises(ValueError, match="uint8 grey of one shape"):
        dis.calc(grey, np.zeros((120, 161), np.uint8))
    wide = np.zeros((120, 2 * MAX_WIDTH + 4), np.uint8)
    with pytest.raises(ValueError, match=f"frames up to {MAX_WIDTH} px wide"):
        dis.calc(wide, wide)


@pytest.mark.parametrize(("height", "width", "stride"), [(120, 160, 5), (37, 53, 4), (9, 8, 3)])
def test_a_levels_load_is_the_opencv_calls(height, width, stride):
    """The compiled level load against OpenCV's border, gradient, difference and dilation (the
    calls it replaced), to the bit: random frames with a few changed pixels, one on the last
    row (its patch and the one beside it only)."""
    rng = np.random.default_rng(height)
    I0 = rng.integers(0, 256, (height, width), dtype=np.uint8)
    I1 = I0.copy()
    I1.reshape(-1)[rng.choice(height * width, 3, replace=False)] ^= 1
    I1[height - 1, width // 2] ^= 1
    level = _Level(height, width, stride)
    level.load(I0, I1, stride)

    def rows(buffer, h, w):
        return buffer[: h * ROW].reshape(h, ROW)[:, :w]

    gx, gy = cv2.spatialGradient(I0)
    bordered = cv2.copyMakeBorder(I1, BORDER, BORDER, BORDER, BORDER, cv2.BORDER_REPLICATE)
    assert np.array_equal(rows(level.P0, height, width), I0)
    assert np.array_equal(rows(level.P1, height + 2 * BORDER, width + 2 * BORDER), bordered)
    assert np.array_equal(rows(level.GX, height, width), gx)
    assert np.array_equal(rows(level.GY, height, width), gy)
    changed = cv2.dilate(cv2.absdiff(I0, I1), np.ones((3, 3), np.uint8))
    hs, ws = level.active.shape
    expected = [
        [changed[a * stride : a * stride + PATCH, b * stride : b * stride + PATCH].any() for b in range(ws)]
        for a in range(hs)
    ]
    assert np.array_equal(level.active, expected)
    assert level.active.any()
