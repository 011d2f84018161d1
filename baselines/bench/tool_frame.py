"""The picture of the hands' tool attachment frames (``docs/tool_frame.png``).

The left hand's ``grip`` site seen from the robot's left in Reach's posture, its axes drawn 10 cm
long (x red, y green, z blue), beside a generated stick held along +z: a tool file's ``grip``
site lands on this frame. Run
``python -m dije_gym.baselines.bench.tool_frame docs/tool_frame.png``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np

AXIS_LENGTH = 0.1  # m
AXIS_COLOURS = ((230, 40, 40), (40, 200, 40), (60, 110, 255))  # x, y, z in RGB


def draw_frame(
    image: np.ndarray, origin: np.ndarray, ends: list[np.ndarray], labels: str = "xyz"
) -> np.ndarray:
    """Arrows from pixel ``origin`` to each of ``ends`` (pixels), labelled (a copy)."""
    frame = image.copy()
    o = tuple(int(round(c)) for c in origin)
    scale = max(0.4, image.shape[1] / 800)
    for end, colour, label in zip(ends, AXIS_COLOURS, labels, strict=True):
        e = tuple(int(round(c)) for c in end)
        cv2.arrowedLine(frame, o, e, colour, max(2, image.shape[1] // 320), cv2.LINE_AA, tipLength=0.2)
        cv2.putText(frame, label, e, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 2, cv2.LINE_AA)
    return frame


def _panel(tool: str | None, width: int, height: int, text: str) -> np.ndarray:
    """Reach (with ``tool`` in the left hand) seen from the robot's left by a camera that
    aims at the hand, the attachment frame's axes drawn over it."""
    import gymnasium as gym
    import mujoco

    import dije_gym  # noqa: F401  (registers the envs)
    from dije_gym.envs.ground_truth import GroundTruthCamera
    from dije_gym.envs.physics import asset_path
    from dije_gym.envs.tools import attach_tool
    from dije_gym.viz import caption, draw_markers

    env = gym.make("DIJE/Reach-v0", tool=tool, reset_noise_scale=0.0)
    env.reset(seed=0)
    qpos = env.unwrapped.data.qpos.copy()
    env.close()
    spec = mujoco.MjSpec.from_file(asset_path("scene.xml"))
    for key in list(spec.keys):  # as the env does: a tool's joints would shift them
        spec.delete(key)
    if tool is not None:
        attach_tool(spec, tool, "left")
    side = spec.worldbody.add_camera(name="side", pos=[0.9, 1.3, 1.75], fovy=40.0)
    side.mode, side.targetbody = mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY, "l_hand"
    model = spec.compile()
    model.vis.global_.offwidth, model.vis.global_.offheight = width, height
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, "side")
        image = renderer.render()
    camera = GroundTruthCamera(model, model.camera("side").id, width, height)
    site = data.site("l_grip")
    origin = camera.project_world(site.xpos, data)[0]
    ends = [camera.project_world(site.xpos + AXIS_LENGTH * a, data)[0] for a in site.xmat.reshape(3, 3).T]
    frame = draw_frame(image, origin, ends)
    if tool is not None:
        frame = draw_markers(frame, camera.project_world(data.site("tool_tip").xpos, data)[0], None)
    return caption(frame, text)


def tool_frame_figure(path: str | Path, width: int = 640, height: int = 480) -> Path:
    """Render the picture to ``path`` (PNG): the bare hand in Reach's posture, and a stick."""
    from dije_gym.envs.tools import generate_tool

    with tempfile.TemporaryDirectory() as folder:
        stick = str(generate_tool(0, kind="stick", hinge=False).write(folder))
        panels = [
            _panel(None, width, height, "l_grip: z out of the fist, x to the thumb"),
            _panel(stick, width, height, "a stick along +z, + at its tip"),
        ]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(path, np.hstack(panels))
    return path


if __name__ == "__main__":
    print(tool_frame_figure(sys.argv[1] if len(sys.argv) > 1 else "docs/tool_frame.png"))
