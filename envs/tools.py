"""Tools in the robot's hands: loading a tool's MJCF file and attaching it to a hand.

A tool file is an MJCF model whose worldbody holds one body (the tool), with a site named
``grip`` on that body (where the hand holds it: the tool is placed so that this site's frame
coincides with the hand's ``l_grip`` / ``r_grip`` site) and a site named ``tip`` anywhere in
the tool (the point the tasks servo). Its elements are renamed with the prefix ``tool_``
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


def tool_path(tool: str | Path) -> Path:
    """A user's tool file, or the name of one shipped in ``dije_gym.assets/tools``
    (``"rake"``, ``"vacuum"``)."""
    path = Path(tool)
    if path.suffix == "" and not path.exists():
        shipped = resources.files("dije_gym.assets") / "tools" / f"{tool}.xml"
        if shipped.is_file():
            return Path(str(shipped))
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


def attach_tool(spec: mujoco.MjSpec, tool: str | Path, hand: str) -> None:
    """Attach the tool file ``tool`` to ``hand`` of the robot in ``spec`` (edited in place)."""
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
    spec.attach(child, prefix=TOOL_PREFIX, site=site)


def robot_contacts(
    model: mujoco.MjModel, data: mujoco.MjData, tool_bodies: np.ndarray, robot_bodies: np.ndarray
) -> list[tuple[str, str]]:
    """Names of the (tool geom, robot geom) pairs in contact in ``data``; the masks are per body."""

    def name(geom: int) -> str:
        return model.geom(geom).name or f"geom {geom}"

    pairs = []
    for c in data.contact[: data.ncon]:
        for mine, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
            if tool_bodies[model.geom_bodyid[mine]] and robot_bodies[model.geom_bodyid[other]]:
                pairs.append((name(mine), name(other)))
    return pairs
