"""``dije-gym demo`` (``run_demo``): a short DIJE-servo video and its PNG strip."""

import imageio.v2 as imageio
import numpy as np
import pytest

from dije_gym.baselines.bench.demo import run_demo

WIDTH, HEIGHT, SECONDS, TARGETS = 160, 120, 2.0, 3


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(out, "walk", SECONDS, seed=4, width=WIDTH, height=HEIGHT, targets=TARGETS)


def panels(row: np.ndarray) -> list[np.ndarray]:
    """A PNG row -> camera, self label, J column, ground truth (below their caption bands)."""
    return [row[HEIGHT // 5 :, i * WIDTH : (i + 1) * WIDTH].astype(int) for i in range(4)]


def test_demo_writes_the_video_and_the_strip(demo):
    video_path, png_path = demo
    assert video_path.suffix == ".mp4" and png_path.suffix == ".png"
    assert video_path.stat().st_size > 0
    with imageio.get_reader(video_path) as reader:
        fps = reader.get_meta_data()["fps"]
        frames = [frame for frame in reader]
    assert fps == pytest.approx(30)  # the env's render_fps
    assert len(frames) == round(SECONDS * fps)
    assert frames[0].shape == (2 * HEIGHT, 2 * WIDTH, 3)  # the 2 x 2 grid
    # the exploration, then one moment per target: rows of the four panels
    assert imageio.imread(png_path).shape == ((1 + TARGETS) * HEIGHT, 4 * WIDTH, 3)


def test_demo_panels_show_different_things(demo):
    strip = imageio.imread(demo[1])
    rows = [strip[r * HEIGHT : (r + 1) * HEIGHT] for r in range(1 + TARGETS)]
    for row in rows:
        camera, label, jacobian, truth = panels(row)
        assert np.abs(jacobian - camera).mean() > 20  # HSV vectors, not the image
        assert np.abs(truth - camera).mean() > 1  # the ground truth tints the robot and person
    # Once the servo has learnt, the estimated label tints the arm red: it is not the camera
    # image, and it is not the ground truth (which tints the person too, and all the robot).
    camera, label, jacobian, truth = panels(rows[-1])
    assert np.abs(label - camera).mean() > 1
    assert (label[..., 0] - camera[..., 0]).mean() > 1  # redder
    assert not np.array_equal(label, truth)


def test_demo_rejects_an_unknown_joint(tmp_path):
    with pytest.raises(ValueError, match="unknown joint"):
        run_demo(tmp_path, seconds=0.1, width=WIDTH, height=HEIGHT, joint="r_knee")
