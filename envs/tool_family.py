"""A seeded family of tools nobody tuned the servo for (re-exported by ``dije_gym.envs.tools``).

``generate_tool(seed)`` draws one tool: a shape (``KINDS``), its lengths, bend, tip offset and
mass, and, for some, a damped passive hinge between the handle and the rest. It is written as
a tool file (``ToolSpec.write``) that any task takes as ``tool=``. Every tool runs along +z of
its grip, out of the fist; the ``tip`` is its far end, where a user would click.

| kind | shape |
|---|---|
| `stick` | a straight rod 0.2-0.8 m |
| `L` | a rod with a perpendicular arm at its end; the tip at the arm's end |
| `T` | a rod with a crossbar at its end; the tip at one end of the bar |
| `Y` | a rod that forks into two branches; the tip at one branch's end |
| `bent` | a rod bent 20-70 deg halfway |
| `offset` | a rod whose tip sits on a short spur to one side of its end |

Every tool ends in a head at its tip, a box 4-10 cm across (the working end: a blade, a
brush), and its rods are 3-5 cm thick: what the head camera must see to follow a point at
320x240, where a 2 cm rod end is about 4 px wide, narrower than the 8 px patches of DIS flow.
Masses are 0.1-1.5 kg in all, spread over the geoms by length; a fifth of the tools (drawn)
have the hinge.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dije_gym.validation import check_bool, check_count, check_seed

KINDS = ("stick", "L", "T", "Y", "bent", "offset")
LENGTH = (0.2, 0.8)  # m, the rod from the grip
MASS = (0.1, 1.5)  # kg, the whole tool
HINGE_SHARE = 0.2  # of the tools have a damped passive hinge
RADIUS = (0.015, 0.025)  # m, the rods'
HEAD = (0.02, 0.05)  # m, the head's half-size across
GRIP_CLEARANCE = 0.03  # m: the rod starts this far out of the fist, clear of the fingers


@dataclass(frozen=True)
class ToolSpec:
    """One generated tool: its parameters and its MJCF text."""

    name: str
    kind: str
    length: float
    mass: float
    hinge: bool
    xml: str

    def write(self, folder: str | Path) -> Path:
        """Write ``<folder>/<name>.xml`` (the folder is made) and return its path."""
        path = Path(folder) / f"{self.name}.xml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.xml)
        return path


def _across(rng: np.random.Generator) -> np.ndarray:
    """A random unit direction across the rod (perpendicular to z)."""
    a = rng.uniform(0, 2 * np.pi)
    return np.array([np.cos(a), np.sin(a), 0.0])


def _text(v: np.ndarray) -> str:
    return " ".join(f"{x:.4f}" for x in v)


def _capsule(name: str, a: np.ndarray, b: np.ndarray, mass: float, radius: float) -> str:
    ends = _text([*a, *b])
    return f'<geom name="{name}" type="capsule" size="{radius:.4f}" fromto="{ends}" mass="{mass:.4f}"/>'


def _segments(kind: str, length: float, rng: np.random.Generator) -> tuple[list[tuple], np.ndarray]:
    """The shape's rod segments (start, end) after the handle, in the grip frame, and the tip."""
    z = np.array([0.0, 0.0, 1.0])
    side = _across(rng)
    end = z * length
    if kind == "stick":
        return [], end
    if kind == "L":
        arm = end + side * rng.uniform(0.08, 0.25)
        return [(end, arm)], arm
    if kind == "T":
        half = rng.uniform(0.06, 0.2)
        return [(end - side * half, end + side * half)], end + side * half
    if kind == "Y":
        angle = rng.uniform(0.3, 0.7)
        branch = rng.uniform(0.08, 0.2)
        tips = [end + branch * (np.cos(angle) * z + s * np.sin(angle) * side) for s in (1, -1)]
        return [(end, tips[0]), (end, tips[1])], tips[0]
    if kind == "bent":
        bend = np.deg2rad(rng.uniform(20, 70))
        middle = end / 2
        tip = middle + (length / 2) * (np.cos(bend) * z + np.sin(bend) * side)
        return [(middle, tip)], tip
    if kind == "offset":
        spur = end + side * rng.uniform(0.03, 0.08)
        return [(end, spur)], spur
    raise ValueError(f"unknown tool kind {kind!r}; valid: {', '.join(KINDS)}")


def generate_tool(seed: int, kind: str | None = None, hinge: bool | None = None) -> ToolSpec:
    """The tool of ``seed`` (its kind and hinge drawn unless given)."""
    rng = np.random.default_rng(check_seed("seed", seed))
    kind = KINDS[int(rng.integers(len(KINDS)))] if kind is None else kind
    if kind not in KINDS:
        raise ValueError(f"unknown tool kind {kind!r}; valid: {', '.join(KINDS)}")
    drawn_hinge = bool(rng.random() < HINGE_SHARE)
    hinge = drawn_hinge if hinge is None else check_bool("hinge", hinge)
    length = float(rng.uniform(*LENGTH))
    mass = float(rng.uniform(*MASS))
    radius = float(rng.uniform(*RADIUS))
    head = rng.uniform(*HEAD, size=3)
    segments, tip = _segments(kind, length, rng)
    start = np.array([0.0, 0.0, GRIP_CLEARANCE])
    rod_end = np.array([0.0, 0.0, length / 2 if kind == "bent" else length])  # a bent rod ends at the bend
    pieces = [(start, rod_end), *segments]
    lengths = np.array([np.linalg.norm(b - a) for a, b in pieces])
    # The head takes a fifth of the mass, the rods the rest by length.
    masses = 0.8 * mass * lengths / lengths.sum()
    if hinge:  # a quarter of the way out the rod swings on a hinge across it
        pivot = start + (rod_end - start) * 0.25
        fixed = [_capsule("handle", start, pivot, masses[0] * 0.25, radius)]
        pieces[0] = (pivot, rod_end)
        masses[0] *= 0.75
    else:
        fixed = []
    swinging = [
        _capsule(f"part_{i}", a, b, m, radius)
        for i, ((a, b), m) in enumerate(zip(pieces, masses, strict=True))
    ]
    swinging.append(
        f'<geom name="head" type="box" size="{_text(head)}" pos="{_text(tip)}" mass="{0.2 * mass:.4f}"/>'
    )
    swinging.append(f'<site name="tip" pos="{_text(tip)}"/>')
    if hinge:
        joint = (
            f'<joint name="hinge" type="hinge" pos="{_text(pivot)}" axis="{_text(_across(rng))}" '
            'damping="0.5" range="-0.5 0.5" limited="true"/>'
        )
        inner = "\n        ".join([joint, *swinging])
        body = "\n      ".join([*fixed, f'<body name="swing">\n        {inner}\n      </body>'])
    else:
        body = "\n      ".join(swinging)
    name = f"tool_{seed}_{kind}{'_hinge' if hinge else ''}"
    about = f"{kind}, {length:.2f} m, {mass:.2f} kg{', hinge' if hinge else ''}"
    xml = f"""<!-- dije_gym.envs.tools.generate_tool({seed}): {about} -->
<mujoco model="{name}">
  <compiler angle="radian"/>
  <default>
    <geom contype="0" conaffinity="0" group="2" rgba="0.75 0.6 0.35 1"/>
    <site group="4" size="0.012"/>
  </default>
  <worldbody>
    <body name="{kind.lower()}">
      <site name="grip"/>
      {body}
    </body>
  </worldbody>
</mujoco>
"""
    return ToolSpec(name, kind, length, mass, hinge, xml)


def tool_family(n: int, seed: int = 0) -> list[ToolSpec]:
    """``n`` tools from seeds ``seed``, ``seed + 1``, ...: every kind in turn (so a family of
    6 or more holds each), the rest drawn."""
    n, seed = check_count("n", n, "tools"), check_seed("seed", seed)
    return [generate_tool(seed + i, kind=KINDS[i % len(KINDS)]) for i in range(n)]
