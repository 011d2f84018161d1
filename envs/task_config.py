"""``TaskConfig``: everything that defines one DIJE task, as one frozen, validated value.

Each task class holds its defaults (``ReachEnv.default_config``); the keyword arguments of
``gym.make`` replace fields (``TaskConfig.configure``), and the result is checked once, here,
before any model is built. The env pickles from the keyword arguments it was given.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from dije_gym.envs.distractor import DISTRACTOR_MODES, Stage
from dije_gym.envs.physics import MAX_IMAGE_SIZE, ROBOT_JOINTS
from dije_gym.envs.tools import TIP_SITE, TOOL_PREFIX, hand_site
from dije_gym.validation import check_bool, check_count, check_number, is_int

RENDER_MODES = ("rgb_array",)
TOOL_TIP_SITE = TOOL_PREFIX + TIP_SITE
# success_px scales with the image: 6 px at 320 wide.
SUCCESS_PX_PER_WIDTH = 6.0 / 320
# Frames simulated at reset when a tool is held: its weight bends the arm on its position
# servos (a 1.5 kg tool at 0.8 m droops the shoulder for about a second) and swings its
# passive joints; an episode starting mid-droop shows the learner motion it did not command.
TOOL_SETTLE_FRAMES = 45


def _check_size(name: str, value: Any) -> int:
    if not is_int(value):
        raise ValueError(f"{name} must be an int number of pixels in 1..{MAX_IMAGE_SIZE}, got {value!r}")
    if not 1 <= value <= MAX_IMAGE_SIZE:
        raise ValueError(f"{name} must be in 1..{MAX_IMAGE_SIZE} pixels, got {value}")
    return int(value)


@dataclass(frozen=True)
class TaskConfig:
    """One task's definition. The fields above ``distractor`` are the task's own (the class
    default fixes them); the rest, and the fields named in ``MAKE_KWARGS``, are ``gym.make``
    keyword arguments (documented in ``ReachEnv``'s Arguments table).

    Attributes:
        keyframe: the MJCF keyframe (``assets/humanoid.xml``) that holds the task posture.
        active_joints: the joints the actions drive, in action order.
        self_site: the site whose visible surface is the tracked point.
        redefine_self_site: the site p_self moves to at ``redefine_self_at``.
        stage: where the distractor person walks, sits or waves.
        scene_file: the scene MJCF in ``dije_gym.assets``.
        tool: a shipped tool's name or a tool file (None: bare hands).
        tool_hand: ``left`` or ``right``.
        max_dq: rad per frame of an action of 1.
        target_joint_spread: rad around the current angles that targets are drawn from.
        max_target_lead: rad a servo target may lead the measured angle (None: no limit);
            where a closed chain or a tool's load stalls a joint, increments would otherwise
            pile up in its target and release later in a jerk.
        settle_frames: frames simulated at reset for the arm and passive joints to come to
            rest (None: ``TOOL_SETTLE_FRAMES`` where a tool is held, else 0).
        simulate_targets: draw targets where the physics takes the point (closed chains,
            passive joints) rather than by kinematics alone.
    """

    keyframe: str
    active_joints: tuple[str, ...]
    self_site: str
    redefine_self_site: str
    stage: Stage
    scene_file: str = "scene.xml"
    tool: str | None = None
    tool_hand: str = "left"
    max_dq: float = 0.05
    target_joint_spread: float = 0.5
    max_target_lead: float | None = None
    settle_frames: int | None = None
    simulate_targets: bool = False
    distractor: str = "none"
    width: int = 320
    height: int = 240
    render_mode: str | None = None
    success_px: float | None = None
    success_frames: int = 10
    distance_reward_weight: float = 1.0
    success_reward_weight: float = 1.0
    target_margin: float = 0.1
    min_target_distance: float = 0.0
    reset_noise_scale: float = 0.05
    retarget_every: int | None = None
    redefine_self_at: int | None = None
    shadows: bool = False
    multisample: bool = False
    tool_texture: bool = True

    def __post_init__(self) -> None:
        checked: dict[str, Any] = {
            "width": _check_size("width", self.width),
            "height": _check_size("height", self.height),
            "active_joints": self._checked_joints(self.active_joints),
            "max_dq": check_number("max_dq", self.max_dq, "rad per frame"),
            "success_frames": check_count("success_frames", self.success_frames, "frames"),
            "distance_reward_weight": check_number(
                "distance_reward_weight", self.distance_reward_weight, "reward per diagonal", allow_low=True
            ),
            "success_reward_weight": check_number(
                "success_reward_weight", self.success_reward_weight, "reward per frame", allow_low=True
            ),
            "target_margin": check_number(
                "target_margin", self.target_margin, "image fraction", allow_low=True
            ),
            "target_joint_spread": check_number("target_joint_spread", self.target_joint_spread, "rad"),
            "min_target_distance": check_number(
                "min_target_distance", self.min_target_distance, "image width fraction", allow_low=True
            ),
            "reset_noise_scale": check_number(
                "reset_noise_scale", self.reset_noise_scale, "rad", allow_low=True
            ),
            "retarget_every": check_count("retarget_every", self.retarget_every, "frames", optional=True),
            "redefine_self_at": check_count(
                "redefine_self_at", self.redefine_self_at, "frames", optional=True
            ),
            **{
                name: check_bool(name, getattr(self, name))
                for name in ("shadows", "multisample", "tool_texture")
            },
        }
        if self.settle_frames is not None:
            checked["settle_frames"] = int(self.settle_frames)
            if checked["settle_frames"] < 0:
                raise ValueError(f"settle_frames must be >= 0, got {self.settle_frames!r}")
        if self.success_px is not None:
            checked["success_px"] = check_number("success_px", self.success_px, "px")
        if checked["target_margin"] >= 0.5:
            raise ValueError(f"target_margin must be below 0.5 of the image, got {self.target_margin}")
        if min(checked["width"], checked["height"]) * (1.0 - 2.0 * checked["target_margin"]) < 1.0:
            raise ValueError(
                f"a {checked['width']}x{checked['height']} image inside a {self.target_margin:.0%} margin "
                "leaves no pixel for the tracked point and its targets: use a larger image or a lower "
                "target_margin"
            )
        # The farthest a target inside the margin can lie from a point in view: from one image
        # corner to the margin's far corner.
        reach = (1.0 - checked["target_margin"]) * math.hypot(checked["width"], checked["height"])
        if checked["min_target_distance"] * checked["width"] > reach:
            raise ValueError(
                f"min_target_distance ({self.min_target_distance} image widths) is further than any "
                f"target inside the {self.target_margin:.0%} margin can lie from a point in view "
                f"({reach / checked['width']:.2f} image widths): lower it or target_margin"
            )
        if self.distractor not in DISTRACTOR_MODES:
            raise ValueError(
                f"unknown distractor mode {self.distractor!r}; valid modes: {', '.join(DISTRACTOR_MODES)}"
            )
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {self.render_mode!r}; valid: {list(RENDER_MODES)} or None")
        if self.max_target_lead is not None:
            checked["max_target_lead"] = check_number("max_target_lead", self.max_target_lead, "rad")
        hand_site(self.tool_hand)  # a clear error for an unknown hand before building anything
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @property
    def reset_settle_frames(self) -> int:
        """``settle_frames``, or by default ``TOOL_SETTLE_FRAMES`` where a tool is held and 0
        for bare hands."""
        if self.settle_frames is not None:
            return self.settle_frames
        return TOOL_SETTLE_FRAMES if self.tool is not None else 0

    @property
    def success_threshold_px(self) -> float:
        """``success_px``, or by default 6 px at 320 wide, scaled with the width."""
        return SUCCESS_PX_PER_WIDTH * self.width if self.success_px is None else self.success_px

    @staticmethod
    def _checked_joints(joints: Any) -> tuple[str, ...]:
        if isinstance(joints, str):
            raise ValueError(f"active_joints must be a list of joint names, not the string {joints!r}")
        joints = tuple(joints)
        bad = [j for j in joints if j not in ROBOT_JOINTS]
        if bad:
            raise ValueError(f"unknown joints {bad} in active_joints; valid joints: {list(ROBOT_JOINTS)}")
        if not joints or len(set(joints)) != len(joints):
            raise ValueError(
                f"active_joints must be one or more distinct joints of {list(ROBOT_JOINTS)}, "
                f"got {list(joints)}"
            )
        return joints

    def configure(self, **kwargs: Any) -> TaskConfig:
        """This config with ``gym.make``'s keyword arguments applied (None keeps the default).

        A user's tool on a body task (one with no tool of its own) makes the tool's tip the
        tracked point, unless ``self_site`` is given.
        """
        unknown = sorted(set(kwargs) - set(MAKE_KWARGS))
        if unknown:
            raise ValueError(f"unknown keyword arguments {unknown}; valid: {', '.join(MAKE_KWARGS)}")
        changes = {k: v for k, v in kwargs.items() if v is not None or k in NONE_MEANS_OFF}
        if changes.get("tool") is not None and self.tool is None and kwargs.get("self_site") is None:
            changes["self_site"] = TOOL_TIP_SITE
        return dataclasses.replace(self, **changes)


# The gym.make keyword arguments, in the order of the Arguments table.
MAKE_KWARGS = (
    "distractor",
    "width",
    "height",
    "render_mode",
    "active_joints",
    "max_dq",
    "self_site",
    "success_px",
    "success_frames",
    "distance_reward_weight",
    "success_reward_weight",
    "target_margin",
    "target_joint_spread",
    "min_target_distance",
    "reset_noise_scale",
    "retarget_every",
    "redefine_self_at",
    "redefine_self_site",
    "shadows",
    "multisample",
    "tool",
    "tool_hand",
    "tool_texture",
)
# Keyword arguments whose None is a value (off), not "the task's default".
NONE_MEANS_OFF = ("render_mode", "retarget_every", "redefine_self_at")
