"""``DIJE/Rake-v0``: move a rake held in both hands so that its head reaches a target pixel."""

from __future__ import annotations

import mujoco

from dije_gym.envs.distractor import Stage
from dije_gym.envs.servo_env import ServoEnv
from dije_gym.envs.task_config import TaskConfig


class RakeEnv(ServoEnv):
    r"""
    ## Description
    The bimanual rake experiment of the DIJE paper (section IV-C): the humanoid holds a rake
    (`dije_gym/assets/tools/rake.xml`) in both hands and must bring the rake's head onto a
    target pixel with `l_shoulder_p`, `l_elbow_p` and `r_elbow_p`. The right hand holds the
    end of the shaft; the left hand holds the shaft further down and slides freely along it
    (a sleeve on a slide joint, joined to the left hand's grip by a connect constraint: not a
    weld). Nobody tells the robot how the two arms share the rake: moving either arm moves
    the head, and the other hand follows along the shaft, the bimanual motion the paper saw
    emerge.

    The chain is closed, so the right hand cannot hold the rake rigidly with its other
    joints locked (the rake would then have one degree of freedom left): the right grip is a
    pivot, two passive hinges across the shaft, as the paper's soft hand gives. Joints that
    are not active are locked at the task posture.

    Ground truth in a closed chain: `ground_truth().jacobian` is the tree Jacobian with
    respect to the active joints, the passive pivot and slide held (for the head, only
    `r_elbow_p` moves it along the tree); the flow is the measured motion, which the passive
    joints share. The Jacobian the head actually follows, dp = J dq with dq the measured
    active joint motion, is `motion_jacobian()` (measured by simulation, as the oracle uses
    it); DIJE learns that one from the images.

    ## Action Space
    `Box(-1, 1, (3,), float32)`: increments of the position targets of `l_shoulder_p`,
    `l_elbow_p`, `r_elbow_p`, times `max_dq` rad per frame.

    ## Observation Space
    As `ReachEnv`; `self_point` is the pixel of the rake's head (the surface seen at the
    `tool_tip` site).

    ## Rewards
    As `ReachEnv`: `reward_dist` = -`distance_reward_weight` * d / D and `reward_success` =
    `success_reward_weight` * [d <= `success_px`].

    ## Starting State
    The task posture (right hand before the chest, left arm forward and low, the shaft
    running forward, left and down) with uniform noise of `reset_noise_scale` rad on the
    active joints, then 45 simulated frames in which the pivot and the sleeve come to rest.
    Targets are where the physics takes the head from a random servo target within
    `target_joint_spread` (0.2) rad (30 simulated frames), inside the image margin.

    ## Episode End
    No termination; truncated after 600 frames (20 s) by `gym.make`.

    ## Arguments
    As `ReachEnv`, with defaults `active_joints` = (`l_shoulder_p`, `l_elbow_p`,
    `r_elbow_p`), `self_site` = `"tool_tip"`, `redefine_self_site` = `"l_wrist"`, `tool` =
    `"rake"`, `tool_hand` = `"right"`. Another tool file works if it has a `hold` site for the
    left hand.

    ## Version History
    - v0: initial release.
    """

    default_config = TaskConfig(
        keyframe="rake",
        active_joints=("l_shoulder_p", "l_elbow_p", "r_elbow_p"),
        self_site="tool_tip",
        redefine_self_site="l_wrist",
        tool="rake",
        tool_hand="right",
        # The shaft is a lever: the head moves ~300 px/rad with l_shoulder_p, 15 px a frame
        # at Reach's 0.05 rad; and the closed chain answers the servos late, so a servo
        # command that fast overshoots. 0.02 rad keeps the head under ~6 px a frame.
        max_dq=0.02,
        max_target_lead=0.03,
        # The lever makes 0.5 rad (Reach's spread) a 150 px throw of the head: targets
        # within 0.2 rad keep it in view.
        target_joint_spread=0.2,
        settle_frames=45,
        simulate_targets=True,
        stage=Stage(viewpoint=(0.1, 0.05), focus=(2.0, 1.2), wave_spot=(1.1, 0.9)),
    )

    def _edit_spec(self, spec: mujoco.MjSpec, posture: dict[str, float]) -> None:
        super()._edit_spec(spec, posture)
        if spec.site("tool_hold") is None:
            raise ValueError(
                f"tool {str(self.tool)!r} has no 'hold' site: DIJE/Rake-v0 joins the left hand to "
                "a tool's 'hold' site (on a body that slides along the shaft)"
            )
        grip = spec.add_equality()
        grip.type, grip.objtype = mujoco.mjtEq.mjEQ_CONNECT, mujoco.mjtObj.mjOBJ_SITE
        grip.name, grip.name1, grip.name2 = "left_hand_on_shaft", "tool_hold", "l_grip"
        # Twice as stiff as MuJoCo's default 0.02 s (3 timesteps, the stable limit is 2).
        grip.solref = [0.01, 1.0]
