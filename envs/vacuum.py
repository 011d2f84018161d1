"""``DIJE/Vacuum-v0``: push a vacuum cleaner held in the left hand so that its head reaches a
target pixel on the floor."""

from __future__ import annotations

import numpy as np

from dije_gym.envs.distractor import Stage
from dije_gym.envs.servo_env import ServoEnv
from dije_gym.envs.targets import line_target
from dije_gym.envs.task_config import TaskConfig

# Where targets lie along the line the head rolls on, m from where it stands (+ forwards):
# it reaches about 0.15 m further out before the stick stands too flat, and back to the feet.
TARGET_LINE = (-0.25, 0.12)
# Targets closer than this (m) to the head would be reached before any servoing.
MIN_TARGET_DISTANCE = 0.06


class VacuumEnv(ServoEnv):
    r"""
    ## Description
    The vacuum-cleaner experiment of the DIJE paper (section IV-C): the humanoid holds a stick
    vacuum cleaner in its left hand, the cleaner's head on the floor, and must bring the head
    onto a target pixel with three pitch joints of its left arm. It is told nothing about the
    tool: the estimator learns the head's image Jacobian from the flow, as for its own wrist.

    The cleaner (`dije_gym/assets/tools/vacuum.xml`) hangs from a passive swivel at the grip,
    so gravity keeps its head on the floor wherever the hand goes; the head pitches freely
    on the stick and rides on four wheels that turn about its lateral axis. It rolls forwards
    and backwards and has to slide, against friction 1, to move sideways: the ratio of the
    two resistances is measured by `dije-gym bench vacuum-resistance` (docs/tools.md). Joints that
    are not active are locked at the task posture, as in Reach.

    Because the swivel, the head and the wheels move passively, the image motion of the head
    is not the tree Jacobian times dq: `ground_truth().jacobian` is the tree Jacobian with
    respect to the active joints (the passive joints held), the flow is the measured motion.

    ## Action Space
    `Box(-1, 1, (3,), float32)`: increments of the position targets of `l_shoulder_p`,
    `l_elbow_p`, `l_wrist_p`, times `max_dq` rad per frame (as in `ReachEnv`).

    ## Observation Space
    As `ReachEnv`: `image`, `joint_pos`, `joint_delta`, `target`, `self_point` (the pixel of
    the cleaner's head, the surface seen at the `tool_tip` site).

    ## Rewards
    As `ReachEnv`: `reward_dist` = -`distance_reward_weight` * d / D and `reward_success` =
    `success_reward_weight` * [d <= `success_px`].

    ## Starting State
    The task posture (left arm forward, elbow bent, the cleaner's stick crossing in front of
    the robot to the floor) with uniform noise of `reset_noise_scale` rad on the active joints,
    then 45 simulated frames in which the cleaner comes to rest. The target is the pixel of a
    point on the line the head rolls on (its forward axis on the floor), drawn uniformly
    from 0.25 m behind to 0.12 m ahead of the head and at least 0.06 m from it, redrawn
    until inside the image margin
    (after 100 draws around the line the head started on). For
    another self site (after a redefinition) targets are drawn as in `ReachEnv`, by
    simulating a random servo target within `target_joint_spread` rad for 30 frames.

    ## Episode End
    No termination; truncated after 600 frames (20 s) by `gym.make`.

    ## Arguments
    As `ReachEnv`, with defaults `active_joints` = (`l_shoulder_p`, `l_elbow_p`, `l_wrist_p`),
    `self_site` = `"tool_tip"`, `redefine_self_site` = `"l_wrist"`, `tool` = `"vacuum"` (a path
    to another tool file works), `tool_hand` = `"left"`.

    ## Version History
    - v0: initial release.
    """

    default_config = TaskConfig(
        keyframe="vacuum",
        active_joints=("l_shoulder_p", "l_elbow_p", "l_wrist_p"),
        self_site="tool_tip",
        redefine_self_site="l_wrist",
        tool="vacuum",
        tool_hand="left",
        # Slower than Reach (0.05): the head follows the hand through a passive swivel and
        # rolls; at full Reach speed it moves 4-5 px a frame, more than the tracker keeps hold of.
        max_dq=0.03,
        settle_frames=45,
        simulate_targets=True,
        # The person walks about 2 m out, behind the cleaner's head as the camera sees it.
        stage=Stage(viewpoint=(0.05, 0.0), focus=(2.1, -0.2), wave_spot=(1.3, 0.1)),
    )

    def rolling_direction(self) -> np.ndarray:
        """Unit world vector (3,), horizontal, along which the head rolls (its forward axis)."""
        head = self.model.site(self.default_config.self_site).bodyid[0]
        forward = self.data.xmat[head].reshape(3, 3)[:, 0] * [1.0, 1.0, 0.0]
        return forward / np.linalg.norm(forward)

    def _sample_target(self) -> np.ndarray:
        if self.self_site != self.default_config.self_site:
            return super()._sample_target()
        line = (self.self_point_world(), self.rolling_direction())
        if self._frame == 0:
            self._home_line = line
        # Around where the head is, or, where it has wandered too far, where it started.
        uv = line_target(
            self.np_random,
            (line, self._home_line),
            TARGET_LINE,
            MIN_TARGET_DISTANCE,
            lambda point: self._gt.project_world(point, self.data)[0],
            self._acceptable_target,
        )
        # Where neither line crosses the margin (the head rolled far off, or out of view), a
        # target the joints can reach, as on the other tasks, instead of ending the episode.
        return super()._sample_target() if uv is None else uv

    def _episode_state(self) -> tuple[str, ...]:
        return (*super()._episode_state(), "_home_line")
