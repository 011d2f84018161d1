"""``dije-gym demo``: the paper's story in one video, the markerless DIJE servo reaching on Reach
while a person walks behind the arm.

``DIJEServo`` starts knowing nothing (J = 0): it babbles gently until its dense Jacobian
estimate at the tracked point is informative, then servoes the wrist onto the target. The
video shows ``targets`` targets in turn (3 by default: the target moves at 1/3 and 2/3 of
it), so the servo reaches three times, the later ones with the J it has learnt. Everything
it uses comes from the camera and its own joint motion (``DIJEWrapper``, DIS flow); the
ground truth is only drawn for comparison. Four panels, camera size each (a 2 x 2 grid in
the MP4):

1. camera: the paper's markers, + (red) at the tracked p_self_est and x (green) at the
   target, a small white circle at the true p_self; caption: time, phase (exploring /
   servo), the true pixel error |p_self - p_target|;
2. the estimated self label (DIJE's k-means self-recognition) tinted red over the image;
3. one column of the estimated dense J in HSV (hue = direction, value = magnitude, full
   brightness at ``J_FULL_SCALE`` px/rad): the active joint that moves the wrist most at
   reset (by the exact J there, only to choose what to show), or ``joint``; the caption
   names it. The estimator also gives the walking person some J where its flow happened to
   correlate with the joint motion; the self label leaves most of it out;
4. the ground-truth labels (robot red, person blue) with the IoU of the estimated self label
   against the ground-truth robot pixels.

The PNG stacks ``1 + targets`` moments, one row of the four panels each: the exploration,
then for each target the frame it is first reached (``info["success"]``: held within
success_px for 10 frames) or, where it never is, the last frame before it moves (the
caption's error shows the miss). ``run_demo`` returns the paths of the MP4 and the PNG.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

from dije_gym.baselines.metrics import iou
from dije_gym.labels import LABEL_ROBOT, LABEL_TOOL
from dije_gym.viz import caption, draw_markers, overlay_labels, vectors_to_hsv

J_FULL_SCALE = 300.0  # px/rad at full brightness of the J panel (the wrist's largest column ~250)
# A seed whose three targets are all reached (``info["success"]``); of seeds 0-7, 1 and 3-7
# reach all three, seed 2 two (8.5 px off the third), seed 0 one (6.0 and 6.4 px off the
# first two, the tracker 6 px from the true wrist: just outside the 6 px tolerance).
DEFAULT_SEED = 4
EXPLORE_STILL_S = 0.5  # the exploration moment of the PNG, s after reset (exploration >= 1 s)


def demo_panels(env: gym.Env, obs: dict, info: dict, joint: int, exploring: bool) -> list[np.ndarray]:
    """The four panels of the current frame (camera size each, RGB uint8)."""
    u = env.unwrapped
    image = obs["image"]
    t = info["frame"] / u.metadata["render_fps"]
    phase = "exploring" if exploring else "servo"

    camera = draw_markers(image, obs["p_self_est"], obs["target"])
    if info["self_in_view"]:
        centre = tuple(int(c) for c in np.rint(info["p_self"]))
        cv2.circle(camera, centre, max(2, u.width // 100), (255, 255, 255), 1, cv2.LINE_AA)
    camera = caption(camera, f"t {t:4.1f} s  {phase}  true error {info['distance_px']:.1f} px")

    estimated = obs["self_label"].astype(bool)
    label = caption(overlay_labels(image, np.where(estimated, LABEL_ROBOT, 0)), "self label (DIJE estimate)")

    column = obs["dense_jacobian"][..., joint]  # (H, W, 2): the wrapper's stride is 1
    name = u.active_joints[joint]
    jacobian = caption(
        vectors_to_hsv(column, J_FULL_SCALE), f"J column {name}, full {J_FULL_SCALE:.0f} px/rad"
    )

    gt = u.ground_truth().labels
    overlap = iou(estimated, (gt == LABEL_ROBOT) | (gt == LABEL_TOOL))
    truth = caption(overlay_labels(image, gt), f"ground truth  IoU(self label) {overlap:.2f}")
    return [camera, label, jacobian, truth]


def run_demo(
    out_dir: str | Path = "outputs",
    distractor: str = "walk",
    seconds: float = 10.0,
    seed: int = DEFAULT_SEED,
    width: int = 320,
    height: int = 240,
    targets: int = 3,
    joint: str | None = None,
    flow: str = "dis",
    quality: float = 6.0,
) -> tuple[Path, Path]:
    """Run the DIJE servo on Reach for ``seconds`` and render it; return (MP4 path, PNG path).

    ``targets``: how many targets the video shows (a new one every ``frames // targets + 1``
    frames). ``joint``: the active joint whose J column panel 3 shows (default: the one that
    moves the wrist most at reset). ``flow``: the wrapper's flow backend. ``quality``: the
    MP4's (imageio, 0-10).
    """
    import dije_gym
    from dije_gym.baselines import DIJEServo
    from dije_gym.envs.reach import ReachEnv

    if targets < 1:
        raise ValueError(f"targets must be >= 1, got {targets!r}")
    cv2.setNumThreads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    video_path, png_path = out / f"reach_{distractor}.mp4", out / f"reach_{distractor}.png"
    # The target schedule goes to gym.make, before there is an instance to ask for its rate.
    frames = max(1, int(round(seconds * ReachEnv.metadata["render_fps"])))
    retarget_every = frames // targets + 1  # the last target stays to the end
    env = dije_gym.DIJEWrapper(
        gym.make(
            "DIJE/Reach-v0",
            distractor=distractor,
            width=width,
            height=height,
            render_mode="rgb_array",
            retarget_every=retarget_every,
            max_episode_steps=None,
        ),
        flow=flow,
    )
    try:
        u = env.unwrapped
        fps = u.metadata["render_fps"]
        if joint is not None and joint not in u.active_joints:
            raise ValueError(f"unknown joint {joint!r}; active joints: {', '.join(u.active_joints)}")
        policy = DIJEServo(env, seed=seed)
        obs, info = env.reset(seed=seed)
        policy.reset()
        if joint is None:  # the joint with the longest column of the exact J at the start
            j = int(np.argmax(np.linalg.norm(u.self_point_jacobian(), axis=0)))
        else:
            j = u.active_joints.index(joint)
        explore_at = min(frames, max(1, int(round(EXPLORE_STILL_S * fps))))
        stills: list[np.ndarray | None] = [None] * (1 + targets)
        reached, final_px = [False] * targets, [float("nan")] * targets
        bar = tqdm(range(1, frames + 1), desc=f"demo: DIJE servo, Reach, {distractor}", unit="frame")
        with imageio.get_writer(video_path, fps=fps, macro_block_size=1, quality=quality) as video:
            for k in bar:
                obs, _, _, _, info = env.step(policy.act(obs))
                panels = demo_panels(env, obs, info, j, policy.exploring)
                video.append_data(np.vstack([np.hstack(panels[:2]), np.hstack(panels[2:])]))
                s = k // retarget_every  # the target segment: the target moves at multiples
                last = k == frames or (k + 1) % retarget_every == 0
                if k == explore_at:
                    stills[0] = np.hstack(panels)
                if not reached[s] and (info["success"] or last):
                    stills[1 + s] = np.hstack(panels)
                    reached[s] = info["success"]
                if last:
                    final_px[s] = info["distance_px"]
                bar.set_postfix(
                    error=f"{info['distance_px']:.0f} px", reached=f"{sum(reached)}/{targets}", refresh=False
                )
    finally:
        env.close()
    imageio.imwrite(png_path, np.vstack([row for row in stills if row is not None]))
    errors = ", ".join(f"{e:.1f}" for e in final_px)
    tqdm.write(f"demo: seed {seed}, {sum(reached)} of {targets} targets reached; final errors {errors} px")
    return video_path, png_path
