"""``dije-gym demo``: the Reach task with a walking person, rendered with its ground truth.

Writes an MP4 (and a PNG strip of four moments) of three panels: the head camera with the
paper's markers (+ p_self, x p_target), the ground-truth labels (robot red, person blue) and
the exact optical flow in HSV (hue = direction, value = magnitude).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

from dije_gym.baselines import MotorBabbling
from dije_gym.viz import caption, overlay_labels, vectors_to_hsv

FLOW_FULL_SCALE = 8.0  # px/frame at full brightness


def demo_frame(env: gym.Env, obs: dict, info: dict) -> np.ndarray:
    gt = env.unwrapped.ground_truth()
    camera = caption(env.render(), f"t = {info['frame'] / 30:4.1f} s  d = {info['distance_px']:5.1f} px")
    labels = caption(overlay_labels(obs["image"], gt.labels), "labels (ground truth)")
    flow = caption(vectors_to_hsv(gt.flow, FLOW_FULL_SCALE), "flow (ground truth)")
    return np.hstack([camera, labels, flow])


def run_demo(
    out_dir: str | Path = "outputs",
    distractor: str = "walk",
    seconds: float = 10.0,
    seed: int = 0,
    width: int = 320,
    height: int = 240,
) -> tuple[Path, Path]:
    """Render the demo; return the paths of the MP4 and the PNG."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(
        "DIJE/Reach-v0",
        distractor=distractor,
        width=width,
        height=height,
        render_mode="rgb_array",
        retarget_every=90,
    )
    policy = MotorBabbling(env, seed=seed)
    frames = int(round(seconds * env.unwrapped.metadata["render_fps"]))
    video_path, png_path = out / f"reach_{distractor}.mp4", out / f"reach_{distractor}.png"
    stills = []
    try:
        obs, info = env.reset(seed=seed)
        policy.reset()
        with imageio.get_writer(
            video_path, fps=env.unwrapped.metadata["render_fps"], macro_block_size=1, quality=8
        ) as video:
            for k in tqdm(range(frames), desc=f"demo: Reach, distractor={distractor}", unit="frame"):
                obs, _, _, _, info = env.step(policy.act(obs))
                frame = demo_frame(env, obs, info)
                video.append_data(frame)
                if k in np.linspace(frames // 8, frames - 1, 4).astype(int):
                    stills.append(frame)
    finally:
        env.close()
    imageio.imwrite(png_path, np.vstack(stills))
    return video_path, png_path
