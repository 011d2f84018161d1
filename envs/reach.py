"""``DIJE/Reach-v0``: servo the left wrist, seen by the head camera, onto a target pixel."""

from __future__ import annotations

from dije_gym.envs.distractor import Stage
from dije_gym.envs.servo_env import ServoEnv
from dije_gym.envs.task_config import TaskConfig


class ReachEnv(ServoEnv):
    r"""
    ## Description
    The reaching experiment of the DIJE paper (Toshimitsu et al., section IV): a humanoid upper
    body (torso on a stand, 2-joint neck, two 7-joint arms) looks at its raised left arm with
    its head camera and must bring a point of its body, the left wrist by default, onto a
    target pixel, while a person may move in the background. The agent sees camera images and
    its own joint motion; exact pixel positions are privileged and only in `info`.

    One step is one camera frame at 30 fps (10 physics steps of 1/300 s). The neck holds the
    task's viewing angles (`neck_y` 0.85 rad left, `neck_p` 0.5 rad down, so that the wrist and the elbow are both in view); joints that are not
    active are locked at the task posture (a large armature on their dofs), so that all the
    robot's image motion is explained by the active joints.

    ## Action Space
    `Box(-1, 1, (Nj,), float32)`, one value per active joint (default `l_shoulder_p`,
    `l_shoulder_r`, `l_shoulder_y`, `l_elbow_p`, the paper's reach joints).

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | i | increment of the position target of `active_joints[i]`, times `max_dq` | -1 | 1 | `max_dq` rad / frame |

    The new target is clipped to the joint's range; values outside [-1, 1] are clipped; an
    action of another shape or with NaN / inf raises `ValueError`.

    ## Observation Space
    `Dict`:

    | Key | Shape | Dtype | Meaning | Unit |
    |-----|-------|-------|---------|------|
    | `image` | (H, W, 3) | uint8 | head-camera RGB frame | - |
    | `joint_pos` | (Nj,) | float32 | measured angles of the active joints | rad |
    | `joint_delta` | (Nj,) | float32 | measured joint displacement since the previous frame (zero after reset) | rad / frame |
    | `joint_target` | (Nj,) | float32 | position targets of the active joints' servos: the sum of the agent's increments (the robot's own commands) | rad |
    | `target` | (2,) | float32 | target pixel p_target (u column, v row) | px |
    | `self_point` | (2,) | float32 | pixel of the tracked point at reset (the paper's mouse click); updated when the point is redefined | px |

    The tracked point is the surface point the camera sees at the self site's pixel when it
    is defined (what a click there marks), fixed to the limb it lies on; the site itself where
    that surface is not the limb around it (hidden or out of view).

    Privileged values in `info`: `p_self` (true pixel of the tracked point every frame),
    `p_target`, `distance_px`, `within_success_px`, `success`, `self_site`,
    `self_in_view`, `reward_dist`, `reward_success`, `frame`. Nothing else is privileged:
    observation sets that claim to be non-privileged read the observation alone.

    ## Rewards
    With d the pixel distance between the true p_self and p_target and D the image diagonal:

    - `reward_dist` = -`distance_reward_weight` * d / D
    - `reward_success` = `success_reward_weight` * [d <= `success_px`]

    and `reward = reward_dist + reward_success` exactly.

    ## Success
    `info["success"]` is True once d <= `success_px` (6 px at 320 wide, scaled with the width)
    has held for `success_frames` (10) consecutive frames; it falls back to False as soon as d
    exceeds `success_px` again, and the count restarts when the target moves.

    ## Starting State
    The task posture (left arm raised forward and out, elbow bent) with uniform noise in
    [-`reset_noise_scale`, `reset_noise_scale`] rad on each active joint, position targets at
    the joint angles. The target is the projection of the tracked site at a random joint
    configuration within `target_joint_spread` rad of the start (so it is reachable), redrawn
    until it lies inside a `target_margin` image margin; `reset(options={"target": (u, v)})`
    sets it instead. The distractor's motion is drawn from the same seed.

    ## Episode End
    No termination; `gym.make` truncates after 600 frames (20 s). Pass `max_episode_steps`
    to `gym.make` for other lengths.

    ## Arguments
    | Argument | Default | Meaning |
    |----------|---------|---------|
    | `distractor` | `"none"` | `none`, `walk`, `chair` or `wave` (see `dije_gym.envs.distractor`) |
    | `width`, `height` | 320, 240 | head-camera image size in px (fovy 49.5 deg) |
    | `render_mode` | None | `"rgb_array"`: `render()` returns the head-camera frame with + at p_self and x at p_target |
    | `active_joints` | the 4 reach joints | any distinct subset of the robot's 16 joints |
    | `max_dq` | 0.05 | rad per frame for an action of 1 |
    | `self_site` | `"l_wrist"` | the tracked point: any site, e.g. `l_elbow`, `l_hand` |
    | `success_px`, `success_frames` | 6 * W / 320, 10 | success tolerance (px) and hold (frames) |
    | `distance_reward_weight`, `success_reward_weight` | 1.0, 1.0 | reward weights |
    | `target_margin`, `target_joint_spread`, `min_target_distance` | 0.1, 0.5, 0.0 | target sampling: image margin fraction, joint spread (rad), least distance from the tracked point (image width fraction) |
    | `reset_noise_scale` | 0.05 | rad of start noise on the active joints |
    | `retarget_every` | None | draw a new target every N frames (where no draw is acceptable, a `RuntimeWarning` says so and the target stays) |
    | `redefine_self_at`, `redefine_self_site` | None, `"l_elbow"` | at frame N (or the first later frame where that site is in view) the tracked point becomes that site, with a new target for it (the paper's wrist-to-elbow click) |
    | `shadows`, `multisample` | False, False | costlier rendering of the colour image (ground truth is unaffected) |
    | `tool`, `tool_hand` | None, `"left"` | an MJCF tool file (a body with `grip` and `tip` sites) held in that hand; its tip becomes the self point (`dije_gym.envs.tools`); the grip site lands on the hand's attachment frame, z out of the fist |
    | `tool_texture` | True | give the tool's material-less geoms the robot's speckled texture (dense flow needs texture inside a tool); False keeps their flat colours |

    Every argument is a field of `env.unwrapped.config` (`TaskConfig`), checked before the
    model is built; the task's own fields (keyframe, tool limits) come from the class.

    ## Version History
    - v0 (0.2.0): observation key `joint_target`; `info["is_success"]` moved to the RL
      wrapper; `tool_texture`; the hands' attachment frames turned z out of the fist (shipped
      tools compensate in their files: same placement, bit for bit).
    - v0: initial release.
    """

    default_config = TaskConfig(
        keyframe="reach",
        active_joints=("l_shoulder_p", "l_shoulder_r", "l_shoulder_y", "l_elbow_p"),
        self_site="l_wrist",
        redefine_self_site="l_elbow",
        stage=Stage(viewpoint=(0.1, 0.1), focus=(1.35, 1.5), wave_spot=(0.65, 0.8)),
    )
