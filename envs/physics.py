"""The MuJoCo side of every DIJE task: model loading, named accessors, stepping and rendering.

Tasks (``reach.py`` and its siblings) talk to the simulation only through this class, so that
joint, site and body look-ups are by name, never by magic index (dm_control's physics/task
split).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from dije_gym.envs._gl import make_renderer
from dije_gym.envs.tools import TOOL_PREFIX, attach_tool
from dije_gym.labels import LABEL_BACKGROUND, LABEL_DISTRACTOR, LABEL_ROBOT, LABEL_TOOL

ROBOT_ROOT_BODY = "base"
DISTRACTOR_PREFIX = "person"
CAMERA_NAME = "head_cam"
MAX_IMAGE_SIZE = 4096
ARM_JOINTS = tuple(
    f"{side}_{joint}"
    for side in ("l", "r")
    for joint in (
        "shoulder_p",
        "shoulder_r",
        "shoulder_y",
        "elbow_p",
        "elbow_y",
        "wrist_r",
        "wrist_p",
    )
)
ROBOT_JOINTS = ("neck_y", "neck_p") + ARM_JOINTS


def asset_path(name: str) -> str:
    """Absolute path of a file shipped in ``dije_gym.assets`` (never relative to the cwd)."""
    path = resources.files("dije_gym.assets") / name
    if not path.is_file():
        raise FileNotFoundError(f"dije_gym asset {name!r} not found at {path}")
    return str(path)


def _cheap_texture_filtering(renderer: mujoco.Renderer) -> None:
    """Sample textures bilinearly from the nearest mip level instead of trilinearly.

    Still mipmapped (no aliasing on the far floor), and a large share of a frame cheaper on
    Mesa's CPU rasteriser (docs/performance.md). MuJoCo exposes no setting for this, so it is
    set on the context's GL textures directly.
    """
    from OpenGL import GL

    context = renderer._mjr_context  # private member of mujoco.Renderer: its MjrContext
    if renderer._gl_context:
        renderer._gl_context.make_current()
    for i in range(context.ntexture):
        target = GL.GL_TEXTURE_2D if context.textureType[i] == 0 else GL.GL_TEXTURE_CUBE_MAP
        GL.glBindTexture(target, int(context.texture[i]))
        GL.glTexParameteri(target, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_NEAREST)
    GL.glBindTexture(GL.GL_TEXTURE_2D, 0)


@dataclass
class FramePoses:
    """What the renderer and the flow ground truth need of one frame's kinematics."""

    xpos: np.ndarray
    xmat: np.ndarray
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    cam_xpos: np.ndarray
    cam_xmat: np.ndarray
    light_xpos: np.ndarray
    light_xdir: np.ndarray

    @classmethod
    def capture(cls, data: mujoco.MjData) -> FramePoses:
        return cls(*(getattr(data, name).copy() for name in cls.__dataclass_fields__))

    def apply(self, data: mujoco.MjData) -> None:
        for name in self.__dataclass_fields__:
            getattr(data, name)[:] = getattr(self, name)


class HumanoidPhysics:
    """MuJoCo model + data of a scene, with named accessors and the head-camera renderers.

    Args:
        scene: file name of the scene MJCF in ``dije_gym.assets``.
        width, height: head-camera image size in pixels.
        shadows: render shadows in the colour image (3-30x slower on a CPU).
        multisample: 4x multisample anti-aliasing and trilinear texture filtering of the colour
            image (by default: neither, see ``_cheap_texture_filtering``).
        tool, tool_hand: a tool file (``tools.attach_tool``) and the hand that holds it.
        tool_texture: give the tool's material-less geoms the project's surface texture.
        keyframe: the MJCF keyframe (``humanoid.xml``) whose joint angles are the task posture
            (``posture``, by joint name).
        edit: called with the ``mujoco.MjSpec`` and ``posture`` before the spec is compiled
            (a task's additions, e.g. the rake's sliding grip).
    """

    def __init__(
        self,
        scene: str,
        width: int,
        height: int,
        shadows: bool = False,
        multisample: bool = False,
        tool: str | None = None,
        tool_hand: str = "left",
        edit: Callable[[mujoco.MjSpec, dict[str, float]], None] | None = None,
        keyframe: str = "home",
        tool_texture: bool = True,
    ) -> None:
        spec = mujoco.MjSpec.from_file(asset_path(scene))
        self.posture = self._read_posture(spec, keyframe)
        if tool is not None:
            for key in list(spec.keys):  # a tool's joints enter qpos mid-tree: the keys no longer fit
                spec.delete(key)
            attach_tool(spec, tool, tool_hand, texture=tool_texture)
        if edit is not None:
            edit(spec, self.posture)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.width, self.height = width, height
        self.camera_name = CAMERA_NAME
        self.camera_id = self.model.camera(CAMERA_NAME).id
        self.body_labels = self._label_bodies()
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.model.vis.quality.offsamples = 0
        # The GL contexts open on the first render, not here: a process that only builds envs
        # (a vector env's parent, reading the spaces) can still fork workers that render.
        self._multisample = bool(multisample)
        self._renderer: mujoco.Renderer | None = None
        self._gt_renderer: mujoco.Renderer | None = None
        self._shadows = bool(shadows)
        self._scene_option = mujoco.MjvOption()

    def _open_renderers(self) -> None:
        """Ground-truth renders must not blend ids or depths across edges: no multisampling,
        so a multisampled colour image needs a second GL context (switching costs time)."""
        if self._gt_renderer is not None:
            return
        self._gt_renderer = make_renderer(self.model, self.height, self.width)
        if self._multisample:
            self.model.vis.quality.offsamples = 4
            self._renderer = make_renderer(self.model, self.height, self.width)
            self.model.vis.quality.offsamples = 0
        else:
            self._renderer = self._gt_renderer
            _cheap_texture_filtering(self._renderer)

    @staticmethod
    def _read_posture(spec: mujoco.MjSpec, keyframe: str) -> dict[str, float]:
        """The keyframe's joint angles by name (its qpos runs in ``ROBOT_JOINTS`` order)."""
        key = spec.key(keyframe)
        if key is None:
            raise ValueError(f"unknown keyframe {keyframe!r}; valid: {[k.name for k in spec.keys]}")
        if len(key.qpos) != len(ROBOT_JOINTS):
            raise ValueError(
                f"keyframe {keyframe!r} has {len(key.qpos)} qpos values; it must give the "
                f"{len(ROBOT_JOINTS)} robot joints {list(ROBOT_JOINTS)} in order"
            )
        return dict(zip(ROBOT_JOINTS, map(float, key.qpos), strict=True))

    # -- named accessors -------------------------------------------------------------------
    def qpos_index(self, joints: list[str] | tuple[str, ...]) -> np.ndarray:
        return np.array([self.model.joint(j).qposadr[0] for j in joints], dtype=np.intp)

    def dof_index(self, joints: list[str] | tuple[str, ...]) -> np.ndarray:
        return np.array([self.model.joint(j).dofadr[0] for j in joints], dtype=np.intp)

    def actuator_index(self, joints: list[str] | tuple[str, ...]) -> np.ndarray:
        """Actuators are named after the joints they drive."""
        return np.array([self.model.actuator(j).id for j in joints], dtype=np.intp)

    def joint_range(self, joints: list[str] | tuple[str, ...]) -> np.ndarray:
        return np.array([self.model.joint(j).range for j in joints], dtype=np.float64)

    def site_names(self) -> list[str]:
        return [self.model.site(i).name for i in range(self.model.nsite)]

    def site_pos(self, site: str, data: mujoco.MjData | None = None) -> np.ndarray:
        return (self.data if data is None else data).site(site).xpos.copy()

    # -- labels ----------------------------------------------------------------------------
    def _label_bodies(self) -> np.ndarray:
        """One label per body: robot (the tree under ``base``), tool, distractor, background."""
        model = self.model
        robot_root = model.body(ROBOT_ROOT_BODY).id
        labels = np.full(model.nbody, LABEL_BACKGROUND, dtype=np.uint8)
        for b in range(1, model.nbody):
            name = model.body(b).name
            if name.startswith(DISTRACTOR_PREFIX):
                labels[b] = LABEL_DISTRACTOR
            elif name.startswith(TOOL_PREFIX):
                labels[b] = LABEL_TOOL
            elif model.body_rootid[b] == robot_root:
                labels[b] = LABEL_ROBOT
        return labels

    # -- stepping --------------------------------------------------------------------------
    def step(self, n_substeps: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n_substeps)

    def forward(self) -> None:
        # After mj_step the kinematics lag qpos by one substep; render and ground truth need them
        # current (in an early measurement the one-substep lag alone gave ground-truth J a 0.39
        # median error against finite differences).
        mujoco.mj_forward(self.model, self.data)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset, by name."""
        return {
            mujoco.mjtWarning(i).name: int(self.data.warning[i].number)
            for i in range(len(self.data.warning))
            if self.data.warning[i].number
        }

    # -- rendering -------------------------------------------------------------------------
    def render_rgb(self) -> np.ndarray:
        self._open_renderers()
        self._renderer.update_scene(self.data, self.camera_id, self._scene_option)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self._shadows
        return self._renderer.render()

    def render_depth_segmentation(self, poses: FramePoses | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Depth (H, W) float32 in m along the optical axis and the body id per pixel (-1: none).

        One segmentation pass read back as colour and depth together: ``mujoco.Renderer``
        would render twice (its depth and segmentation modes are separate), and read-back
        dominates CPU rendering. ``poses`` renders another frame's kinematics (the previous
        one, for flow occlusion) and restores the current ones afterwards.
        """
        current = FramePoses.capture(self.data) if poses is not None else None
        if poses is not None:
            poses.apply(self.data)
        self._open_renderers()
        r = self._gt_renderer
        try:
            r.update_scene(self.data, self.camera_id, self._scene_option)
        finally:
            if current is not None:
                current.apply(self.data)
        scene = r.scene
        flags = scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        # Private members of mujoco.Renderer: its GL context, viewport and MjrContext.
        if r._gl_context:
            r._gl_context.make_current()
        mujoco.mjr_render(r._rect, scene, r._mjr_context)
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        zbuf = np.empty((self.height, self.width), np.float32)
        mujoco.mjr_readPixels(rgb, zbuf, r._rect, r._mjr_context)
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False

        segid = (
            rgb[..., 0].astype(np.int32)
            | (rgb[..., 1].astype(np.int32) << 8)
            | (rgb[..., 2].astype(np.int32) << 16)
        )
        lookup = np.full(scene.ngeom + 1, -1, np.int32)
        for g in scene.geoms[: scene.ngeom]:
            if g.segid != -1 and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM):
                lookup[g.segid + 1] = self.model.geom_bodyid[g.objid]
        body_id = lookup[np.minimum(segid, scene.ngeom)]
        # OpenGL's rows run bottom-up; undo the reversed-Z projection as mujoco.Renderer does.
        extent = self.model.stat.extent
        znear = np.float32(self.model.vis.map.znear * extent)
        zfar = np.float32(self.model.vis.map.zfar * extent)
        c_coef = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
        d_coef = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
        depth = (d_coef / (zbuf[::-1].astype(np.float64) + c_coef)).astype(np.float32)
        return depth, np.ascontiguousarray(body_id[::-1])

    def close(self) -> None:
        for renderer in {id(r): r for r in (self._renderer, self._gt_renderer) if r}.values():
            renderer.close()
        self._renderer = self._gt_renderer = None
