"""Tools in the robot's hands: loading a tool's MJCF file and attaching it to a hand.

A tool file is an MJCF model whose worldbody holds one body (the tool), with a site named
``grip`` on that body (where the hand holds it: the tool is placed so that this site's frame
coincides with the hand's ``l_grip`` / ``r_grip`` attachment site) and a site named ``tip``
anywhere in the tool (the point the tasks servo). The hand's attachment frame has z out of
the fist along the fingers (the approach direction), x towards the thumb and y through the
palm, so a stick along +z of its ``grip`` site points out of the hand.

Dense optical flow needs texture inside a tool, not only at its edges: geoms without a
material get the robot's speckled shell texture, tinted by their ``rgba``
(``texture=False`` keeps their flat colours). Its elements are renamed with the prefix ``tool_``
(bodies ``tool_<name>``, the sites ``tool_grip`` and ``tool_tip``), which is also what labels
its pixels ``LABEL_TOOL`` in the ground truth. The tool may have joints of its own (a vacuum
cleaner's swivel and wheels): they are passive. Angles follow the tool file's own
``<compiler angle=...>`` (MJCF's default, degrees, when it has none), as when it is loaded
alone.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

TOOL_HANDS = ("left", "right")
TOOL_PREFIX = "tool_"
GRIP_SITE, TIP_SITE = "grip", "tip"
SURFACE = "dije_surface"  # the material given to a tool's untextured geoms


def tool_path(tool: str | Path) -> Path:
    """A user's tool file, or the name of one shipped in ``dije_gym.assets/tools``
    (``"rake"``, ``"vacuum"``)."""
    path = Path(tool)
    if path.suffix == "" and not path.exists():
        shipped = resources.files("dije_gym.assets") / "tools" / f"{tool}.xml"
        if shipped.is_file():
            return Path(str(shipped))
    if path.is_dir():
        raise ValueError(f"tool {str(tool)!r} is a folder; give the path of an MJCF file in it")
    if not path.is_file():
        folder = resources.files("dije_gym.assets") / "tools"
        shipped = sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".xml"))
        raise ValueError(
            f"tool file {str(tool)!r} not found; give a path to an MJCF file or one of {shipped}"
        )
    return path


def hand_site(hand: str) -> str:
    if hand not in TOOL_HANDS:
        raise ValueError(f"unknown tool_hand {hand!r}; valid: {', '.join(TOOL_HANDS)}")
    return f"{hand[0]}_grip"


def _texture_plain_geoms(child: mujoco.MjSpec) -> None:
    """Give the geoms without a material the project's speckled surface."""
    plain = [g for g in child.geoms if not g.material]
    if not plain:
        return
    from dije_gym.envs.physics import asset_path

    texture = child.add_texture(name=SURFACE, type=mujoco.mjtTexture.mjTEXTURE_CUBE)
    texture.file = asset_path("textures/robot_shell.png")
    material = child.add_material(name=SURFACE, texuniform=True, texrepeat=[6, 6], specular=0.2)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = SURFACE
    for geom in plain:
        geom.material = SURFACE


def attach_tool(spec: mujoco.MjSpec, tool: str | Path, hand: str, texture: bool = True) -> None:
    """Attach the tool file ``tool`` to ``hand`` of the robot in ``spec`` (edited in place);
    ``texture``: give its material-less geoms the project's surface texture."""
    site = hand_site(hand)
    path = tool_path(tool)
    try:
        child = mujoco.MjSpec.from_file(str(path))
        compiled = child.compile()  # also resolves the grip's orientation (euler, axisangle, ...)
    except Exception as err:  # MuJoCo's parse errors carry the line: pass them on
        raise ValueError(f"tool file {str(path)!r} is not valid MJCF: {err}") from None
    bodies = list(child.worldbody.bodies)
    if len(bodies) != 1:
        raise ValueError(
            f"tool file {str(path)!r} must hold exactly one body in its worldbody, "
            f"found {[b.name for b in bodies]}"
        )
    top = bodies[0]
    free = [
        j.name or f"joint {i} (unnamed)"
        for i, j in enumerate(child.joints)
        if j.type == mujoco.mjtJoint.mjJNT_FREE
    ]
    if free:
        raise ValueError(
            f"tool file {str(path)!r} has the free joint(s) {free}: a held tool hangs from the hand's "
            "attachment frame, so its top body must not be free; remove them (joints inside the tool, "
            "hinges, slides or balls, stay passive)"
        )
    if child.actuators:
        names = [a.name or f"actuator {i} (unnamed)" for i, a in enumerate(child.actuators)]
        raise ValueError(
            f"tool file {str(path)!r} has the actuator(s) {names}: "
            "a tool's joints are passive (the actions drive the robot's active joints only); remove its "
            "<actuator> section"
        )
    sites = {s.name: s for s in child.sites}
    missing = [name for name in (GRIP_SITE, TIP_SITE) if name not in sites]
    if missing:
        raise ValueError(
            f"tool file {str(path)!r} lacks the site(s) {missing}: a tool needs a {GRIP_SITE!r} site on its "
            f"body {top.name!r} and a {TIP_SITE!r} site; found sites {sorted(sites)}"
        )
    grip = sites[GRIP_SITE]
    if grip.parent.name != top.name:
        raise ValueError(
            f"the {GRIP_SITE!r} site must be on the tool's body {top.name!r}, not on {grip.parent.name!r}"
        )
    # Place the body so that the grip frame lands on the hand's site: body pose = grip pose^-1.
    grip_id = compiled.site(GRIP_SITE).id
    inverse = np.zeros(4)
    mujoco.mju_negQuat(inverse, compiled.site_quat[grip_id])
    pos = np.zeros(3)
    mujoco.mju_rotVecQuat(pos, -compiled.site_pos[grip_id], inverse)
    top.pos, top.quat = pos, inverse
    top.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    if texture:
        _texture_plain_geoms(child)
    spec.attach(child, prefix=TOOL_PREFIX, site=site)


def robot_contacts(
    model: mujoco.MjModel, data: mujoco.MjData, tool_bodies: np.ndarray, robot_bodies: np.ndarray
) -> list[tuple[str, str, np.ndarray]]:
    """The (tool geom, robot geom, way out) triples in contact in ``data`` (the masks are per
    body). A geom is named as in the tool file (without the ``tool_`` prefix), or by its index
    in the tool file's geoms where it has no name; the way out is the unit direction (3,), in
    the frame of the tool file's top body, that moves the tool geom out of the robot geom."""
    tool_geoms = [g for g in range(model.ngeom) if tool_bodies[model.geom_bodyid[g]]]
    top = min(model.geom_bodyid[g] for g in tool_geoms) if tool_geoms else 0

    def tool_name(geom: int) -> str:
        name = model.geom(geom).name
        return name[len(TOOL_PREFIX) :] if name else f"geom {tool_geoms.index(geom)} (unnamed)"

    triples = []
    for c in data.contact[: data.ncon]:
        normal = np.asarray(c.frame[:3])  # MuJoCo's contact normal points from geom1 to geom2
        for mine, other, out in ((c.geom1, c.geom2, -normal), (c.geom2, c.geom1, normal)):
            if tool_bodies[model.geom_bodyid[mine]] and robot_bodies[model.geom_bodyid[other]]:
                way = data.xmat[top].reshape(3, 3).T @ out
                triples.append((tool_name(mine), model.geom(other).name or f"geom {other}", way))
    return triples


def describe_direction(v: np.ndarray) -> str:
    """``(0.1, -0.9, 0.4)`` -> ``"-y (0.10, -0.90, 0.40)"``: the dominant axis and the vector."""
    axis = int(np.argmax(np.abs(v)))
    return f"{'+-'[int(v[axis] < 0)]}{'xyz'[axis]} ({v[0]:.2f}, {v[1]:.2f}, {v[2]:.2f})"


# The generated family lives in its own module; it is part of this module's interface.
from dije_gym.envs.tool_family import KINDS, ToolSpec, generate_tool, tool_family  # noqa: E402

__all__ = [
    "KINDS",
    "TOOL_HANDS",
    "ToolSpec",
    "attach_tool",
    "describe_direction",
    "generate_tool",
    "hand_site",
    "robot_contacts",
    "tool_family",
    "tool_path",
]
