"""Image-Jacobian visual servoing: the paper's control law (section IV-B) and its peers.

Every controller here drives the tracked point p_self onto the target pixel with

    dq = k_p J^# (p_target - p_self),   J^# = J^T (J J^T + (lambda sigma_max(J))^2 I)^-1

(a damped pseudo-inverse, damping relative to J's largest singular value so that it does not
depend on J's scale), planned every ``period`` frames and spread evenly over them as joint
increments. They differ only in where J and p_self come from:

- ``DIJEServo``: J_self and p_self_est of ``DIJEWrapper`` (the dense estimate, markerless);
- ``OracleServo``: the exact J and p_self of the simulation (the upper bound);
- ``BroydenServo`` / ``SparseKalmanServo`` (``dije_gym.baselines.controllers.sparse``): one J learnt
  at the tracked point only.

A learning controller starts knowing nothing: J = 0 gives dq = 0. It first explores, with
gentle motor babbling, until its J at the point is informative: the largest standard
deviation of its J columns below ``explore_std`` of J's norm or an absolute bound, whichever
is larger (after at least ``explore_min`` and at most ``explore_max`` frames; relative where
J is large, because a long tool's J and the spread of its estimate are both larger than the
wrist's). How gentle is measured, not set per tool: the same joint motion moves a long
tool's tip several times as far in the image as the wrist, out of the view and faster than
flow and tracker can follow. So the babbling starts slow, and its speed and box are sized
from the image gain seen so far (how far the point moved per radian of measured joint
motion) so that the point moves about ``explore_image_speed`` and strays about
``explore_reach`` of the image width.
When the user redefines p_self (``obs["self_point"]`` changes), the dense estimate already
holds J there; a sparse one must start again.

After the exploration a learning controller keeps its joint motion *persistently exciting*,
the condition under which an adaptive estimate converges: a small dither (``excitation``),
each joint a cosine of its own random period, is added to the command. Reaching alone moves
the arm along the one direction that brings the point to the target and then holds, so the
dense estimate learnt the other directions of J only while exploring, and a person walking
behind the arm during a steady reach fits J = u dq^T / |dq|^2 and is confirmed like the arm
(docs/estimator.md#what-limits-it). Near the target the dither keeps to the null space of
the point's J, where it moves the rest of the arm and leaves the point where it is.

Between the exploration and the first command a learning controller returns to the joint
angles at which the point was given (``return_home``), unless the tracked point agrees with
where J puts it: there the tracker puts the point back where it was given (its loop closure,
``dije_gym.tracking``), so that a track a person took while the arm explored is found again
before the servo drives it.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np

from dije_gym.baselines.controllers.babble import MotorBabbling
from dije_gym.tracking import HOME_STILL_DQ, HOME_STILL_FRAMES, HOME_TOLERANCE
from dije_gym.validation import check_count, check_number

# The servo adapts to what it measures instead of constants per tool:
# - the lag: a position servo follows its target |lead| / |dq| frames late (lead = joint_target
#   - joint_pos, dq the measured motion; ``lag_model="ratio"``); an integrating command loop
#   with gain g and lag d oscillates once g d is large, so the gain is held to g d <=
#   LAG_MARGIN. Under a load the ratio also counts the joints' static offset (3-4 times the
#   response's true lag on Rake and the heavy generated tools), and more so as the arm slows
#   near its target, so the gain falls there: a gain schedule by accident, which the DIJE
#   servo's imperfect J needs on most generated tools and which starves Rake's (its dither
#   then wanders the point). ``lag_model="slope"`` measures the true lag, the slope of a
#   least-squares line of each joint's lead on its dq over the recent moving frames with an
#   intercept (the offset) per joint; with it the heavy tools' arm, an underdamped
#   oscillator on its position servos, swings, which ``adapt_gain`` damps: where the error
#   to the target reversed its direction within OVERSHOOT_FRAMES commands, further than
#   OVERSHOOT_PX beyond it, the gain is cut by GAIN_CUT (once in OVERSHOOT_FRAMES), and it
#   recovers by GAIN_RECOVER a command while the error keeps its direction. Together they
#   reached Rake's first target on 10 of 10 seeds (7 with the ratio) but Vacuum's on 8 (10)
#   and the generated family's on 43 of 60 episodes (48), so they are options
#   (docs/servo.md#adapting-to-the-tool).
# - the loop's gain is
#   g times how much faster the point moves than J predicts (the speed ratio below: the dense
#   J at a thin tool tip comes out at about half its size, as DIS blends the tip with the
#   background), so g is divided by that ratio: at twice the speed the point overshot the
#   target by a few pixels every frame and did not stay within success_px for the ten frames
#   of a success;
# - the speed: the image motion stays below MAX_IMAGE_SPEED of the image width per frame,
#   where flow and tracker keep hold of the point. The command's motion is predicted with J
#   and corrected by how fast the point was seen to move for the motion commanded (a J
#   estimated low makes the point move faster than J predicts).
# - a lost point: where the point stops following the joints (it moves less than a tenth of
#   what J predicts for the measured joint motion, on average), or where it keeps moving but
#   its appearance has not been found under it for UNCONFIRMED_FRAMES moving frames (the
#   tracker's ``unconfirmed``: a track that slipped off a thin tool tip follows the predicted
#   motion, so the first test does not see it), the tracker has lost it, and servoing it
#   would only drive the arm away: the controller returns to the angles at which the point
#   was given (at reset or at the user's redefinition), where the tracker finds the point again
#   (``return_home``), or, after HOME_MAX_TIMES returns, holds still (``lost``) until the user
#   gives a new self point. And the joints never move faster than
#   the image gain measured while exploring allows for the image speed, whatever J says: a J
#   estimated near zero (the background's) would otherwise command the largest increments.
LAG_MARGIN = 0.6
MAX_IMAGE_SPEED = 0.02  # of the image width per frame
LOST_RESPONSE = 0.1  # seen / predicted image motion of the point below which it is lost
# px a frame: the least motion of the point predicted for a frame (by J, or by the explored
# image gain for the still-point test) that the lost tests compare its seen motion with.
COMPARE_PX = 0.5
# On 20 traced episodes of a generated tool family (family seed 200, the servo without this
# test), no track within 5 px of the tip went 16 moving frames without a good match before it
# was lost; 7 of the 9 tracks lost within the first target's 200 frames did, 6-30 frames
# after the loss. 12 frames also fired on 2 good tracks (docs/servo.md#adapting-to-the-tool).
UNCONFIRMED_FRAMES = 16
# ...and only where the flow was rejected on at least this share of those frames: a good track
# on a thin tip turning against a changing background goes 16 frames without a good key match
# while its flow keeps agreeing with the joints. On the 21 traced episodes of the family
# (family seed 0, 13 of them the misses), 6 of the 14 returns the count alone set off while
# servoing came on good tracks (1-4 px from the tip, one 4 px from its target), and those
# tracks' flow was rejected on at most 2 of their last 17 frames; the 8 on lost tracks (8-97 px
# off) on 4 to 16 (docs/servo.md#adapting-to-the-tool).
UNCONFIRMED_REJECTED = 0.15
# px/rad assumed before any motion is seen: above the |J| of the hands and tools here, so
# that the first babbling frames are slow whatever the tool; the measured gain then takes
# over within a few frames. The gain is measured on slower motion than the lag (GAIN_DQ).
PRIOR_IMAGE_GAIN = 1000.0
GAIN_DQ = 2e-4  # rad/frame
LAG_SMOOTHING = 0.1  # weight of a new lag measurement in the running estimate
MOVING_DQ = 1e-3  # rad/frame: slower motion gives no lag measurement
MAX_LAG = 30.0  # frames
LAG_MODELS = ("ratio", "slope")
LAG_FORGET = 0.95  # per moving frame (slope): the line fits about the last 20 moving frames
# The line is fitted once the joints' motion varied by MOVING_DQ (its standard deviation) or
# more: a constant speed tells the slope from the offset apart no better than the ratio.
LAG_SPREAD = 1.0
OVERSHOOT_FRAMES = 5
OVERSHOOT_PX = 3.0
GAIN_CUT = 0.7
GAIN_RECOVER = 1.02
# The return home (``return_home``) ends where the tracker's loop closure puts the point back
# (``dije_gym.tracking``: the joints within HOME_TOLERANCE of the angles at which the point was
# given, still for HOME_STILL_FRAMES); it is given up after HOME_MAX frames (a joint that cannot
# get back), and the servo returns at most HOME_MAX_TIMES for one point.
HOME_MAX = 90
HOME_MAX_TIMES = 3
# The dither's size (``excitation``), in image widths per frame: measured on the estimator's
# servo family (docs/servo.md#persistent-excitation), where it halves the J error.
EXCITATION = 0.006


def damped_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """J^T (J J^T + (damping sigma_max)^2 I)^-1 for a 2 x Nj J; zero for J = 0."""
    J = np.asarray(J, np.float64)
    sigma = np.linalg.norm(J, 2)
    if not np.isfinite(sigma) or sigma < 1e-9:
        return np.zeros(J.T.shape)
    return J.T @ np.linalg.inv(J @ J.T + (damping * sigma) ** 2 * np.eye(J.shape[0]))


class ImageJacobianServo:
    """Base of the servo controllers (``reset()`` / ``act(obs)``).

    Args:
        env: the task (wrapped in ``DIJEWrapper`` where the controller reads its keys).
        gain: k_p, the fraction of the pixel error one command corrects.
        period: frames between commands (the paper: 21, one every 0.7 s at 30 fps).
        damping: lambda of the damped pseudo-inverse, relative to sigma_max(J).
        explore_std, explore_var: J is informative once its largest column standard
            deviation is below ``explore_std`` sigma_max(J) or below sqrt(``explore_var``)
            ((px/rad)^2), whichever is larger.
        explore_min, explore_max: bounds of the exploration, frames.
        explore_spread, explore_speed: the babbling box's largest half-width (rad) and
            speed (of max_dq).
        explore_image_speed, explore_reach: the babbling's image speed of the point (of the
            image width per frame) and how far it strays (of the image width), which size it
            below those largest values.
        max_speed: the largest servo action, as a fraction of max_dq per frame.
        max_image_speed: the largest image speed of the point the servo commands, as a
            fraction of the image width per frame.
        excitation: size of a dither added to the command after the exploration (0: none),
            as the image speed, in image widths per frame, that its joint speed gives at the
            measured image gain (as the babbling is sized). It keeps the joint motion
            persistently exciting (module doc): each active joint follows a cosine of its own
            random period and phase, so that dq turns through the joint space.
        excitation_period: (shortest, longest) period of a joint's dither cosine, s.
        excitation_radius: distance of the point from its target, in image widths, within
            which the dither's part that would move the point fades out (it keeps to the
            null space of the point's J at the target, so that it does not shake the point
            off it).
        return_home: after exploring, and where the point is lost, drive the joints back to
            the angles at which the point was given before servoing: there the tracker puts
            the point back where it was given (its loop closure), whatever the track did
            while exploring (a person walking behind a thin tip takes it).
        home_check: after exploring, the servo returns only where the point's displacement
            from where it was given differs from J times the joints' by more than this
            share of it plus 1 % of the image width: where the track looks lost (J: the
            control law's, the DIJE servo's own-J check aside: ``track_jacobian``). The
            default, 0, returns unless the track agrees with J within that 1 % (a share of
            0.5 let the tracks a person took through: the dense J at a thin tip is too far
            off to tell them apart).
        max_unconfirmed: the point counts as lost once the tracker has carried it this many
            moving frames without its key matching (``SelfPointTracker.unconfirmed``, counted
            afresh after each return home; 0: never: the former servo).
        unconfirmed_rejected: ...and the tracker rejected the flow on at least this share of
            those frames (``SelfPointTracker.unconfirmed_rejected``; 0: the count alone, the
            former servo).
        home_speed: the return's joint speed, as a fraction of max_dq (None: the babbling's,
            sized from the measured image gain). On the family table 1.0 reached 46 first
            targets of 60 against 44 (one run: within the seeds' noise), so it is not the
            default.
        seed: seed of the exploration's generator (None: one from the env's seed, so that the
            env seed alone reproduces an episode).
        lag_model: how the servos' lag is measured: ``"ratio"`` (|lead| / |dq|, the
            default) or ``"slope"`` (the lead's slope on the joint motion, the static offset
            under load apart; module comments).
        adapt_gain: cut the gain where the point overshoots its target (module comments;
            measured with ``lag_model="slope"``, which needs it on heavy tools).
        still_point_test: the point also counts as lost where it stops following the joints
            by the image gain measured while exploring (the running share of the motion that
            gain predicts for the measured joint motion below ``LOST_RESPONSE``, on frames
            further from the target than ``excitation_radius``), its key unmatched for
            ``UNCONFIRMED_FRAMES`` frames (``SelfPointTracker.unmatched``; a tool head that
            the floor holds still while the joints move keeps matching): a track stranded on
            the background, where the dense J is near 0, predicts no motion, and the response
            test, which compares with J's prediction, does not see it.
    """

    learns = True
    # Observation keys the controller reads beyond the task's own (``DIJEWrapper``'s).
    required_keys: tuple[str, ...] = ()

    def __init__(
        self,
        env: gym.Env,
        gain: float = 0.3,
        period: int = 1,
        damping: float = 0.05,
        explore_std: float = 0.2,
        explore_var: float = 2000.0,
        explore_min: int = 30,
        explore_max: int = 150,
        explore_spread: float = 0.15,
        explore_speed: float = 0.3,
        explore_image_speed: float = 0.012,
        explore_reach: float = 0.1,
        max_speed: float = 1.0,
        max_image_speed: float = MAX_IMAGE_SPEED,
        excitation: float = EXCITATION,
        excitation_period: tuple[float, float] = (0.5, 2.0),
        excitation_radius: float = 0.05,
        return_home: bool = True,
        home_check: float = 0.0,
        max_unconfirmed: int = UNCONFIRMED_FRAMES,
        unconfirmed_rejected: float = UNCONFIRMED_REJECTED,
        home_speed: float | None = None,
        seed: int | None = None,
        lag_model: str = "ratio",
        adapt_gain: bool = False,
        still_point_test: bool = True,
    ) -> None:
        self.still_point_test = bool(still_point_test)
        self.adapt_gain = bool(adapt_gain)
        if lag_model not in LAG_MODELS:
            raise ValueError(f"unknown lag_model {lag_model!r}; valid: {', '.join(LAG_MODELS)}")
        self.lag_model = lag_model
        self.return_home = bool(return_home)
        self.home_speed = (
            None if home_speed is None else check_number("home_speed", home_speed, "fraction of max_dq")
        )
        self.max_unconfirmed = (
            0 if max_unconfirmed == 0 else check_count("max_unconfirmed", max_unconfirmed, "frames")
        )
        self.unconfirmed_rejected = check_number(
            "unconfirmed_rejected", unconfirmed_rejected, "share of the unconfirmed frames", allow_low=True
        )
        if self.unconfirmed_rejected > 1:
            raise ValueError(f"unconfirmed_rejected must be in [0, 1], got {unconfirmed_rejected!r}")
        self.home_check = check_number("home_check", home_check, "relative", allow_low=True)
        self.gain = check_number("gain", gain, "fraction of the error per command")
        self.period = check_count("period", period, "frames")
        self.damping = check_number("damping", damping, "relative to sigma_max", allow_low=True)
        self.explore_std = check_number("explore_std", explore_std, "fraction of sigma_max(J)")
        self.explore_var = check_number("explore_var", explore_var, "(px/rad)^2")
        self.explore_min = int(explore_min)
        self.explore_max = check_count("explore_max", explore_max, "frames")
        self.explore_spread = check_number("explore_spread", explore_spread, "rad")
        self.explore_speed = check_number("explore_speed", explore_speed, "fraction of max_dq")
        self.explore_image_speed = check_number(
            "explore_image_speed", explore_image_speed, "fraction of the image width per frame"
        )
        self.explore_reach = check_number("explore_reach", explore_reach, "fraction of the image width")
        self.max_speed = check_number("max_speed", max_speed, "fraction of max_dq")
        if self.max_speed > 1:
            raise ValueError(f"max_speed must be in (0, 1], got {max_speed!r}")
        if not 0 <= self.explore_min <= self.explore_max:
            raise ValueError(f"explore_min must be in 0..explore_max ({explore_max}), got {explore_min!r}")
        missing = [k for k in self.required_keys if k not in env.observation_space.spaces]
        if missing:
            raise ValueError(
                f"{type(self).__name__} needs the observation keys {missing}: wrap the env in "
                "dije_gym.DIJEWrapper"
            )
        self.env = env
        self.image_height, self.image_width = env.observation_space["image"].shape[:2]
        self.max_image_speed = (
            check_number("max_image_speed", max_image_speed, "fraction of the image width per frame")
            * self.image_width
        )
        self.excitation = check_number(
            "excitation", excitation, "fraction of the image width per frame", allow_low=True
        )
        self.excitation_radius = check_number(
            "excitation_radius", excitation_radius, "fraction of the image width", allow_low=True
        )
        low, high = (check_number(f"excitation_period[{i}]", t, "s") for i, t in enumerate(excitation_period))
        if low > high:
            raise ValueError(f"excitation_period must be (shortest, longest), got {excitation_period!r}")
        frame_s = 1.0 / float(env.unwrapped.metadata["render_fps"])
        self._excitation_frames = (low / frame_s, high / frame_s)
        self.max_dq = float(env.unwrapped.max_dq)
        self.action_space = env.action_space
        self.n_joints = int(env.action_space.shape[0])
        self._babble = MotorBabbling(env, seed=seed, spread=self.explore_spread, speed=self.explore_speed)
        self.reset()

    def reset(self) -> None:
        self._babble.reset()
        self._self_point: np.ndarray | None = None
        self._rate = np.zeros(self.n_joints)
        self._frame = 0
        self.lag = 1.0  # frames: the running estimate of the servos' lag
        # Forgetting sums of the lead l_j and the joint motion v_j of each joint over moving
        # frames (weight, v, l, v^2, v l): the slope of l on v is the lag, the intercept the
        # joint's static offset under load.
        self._lag_sums = np.zeros((5, self.n_joints))
        self.speed_ratio = 1.0  # measured / predicted image speed of the point, running
        self.image_gain = PRIOR_IMAGE_GAIN  # px/rad: the point's measured motion per joint motion
        self._gain_seen = False
        self.response = 1.0  # seen / predicted image motion of the point, running, unclipped
        # seen / the explored gain's motion of the point, running, clipped at 1 (still_point_test)
        self.gain_response = 1.0
        self.lost = False
        self.homing = False
        self._homed = 0  # returns so far, for this point
        self._home_frames = self._home_still = 0
        # Where the tracked point was given (at reset, or where the user redefined it): the
        # joint angles and joint targets then, rad. The tracker's loop closure puts the point
        # back when the joints stand there again.
        self._home_q: np.ndarray | None = None
        self._home_target: np.ndarray | None = None
        self._last_q = np.zeros(self.n_joints)  # the joint angles of the last observation, rad
        self._last_point: np.ndarray | None = None
        self._predicted_speed = 0.0
        self._start_exploring()
        # The dither's own stream, a child of the exploration's seed (drawing from the babbling's
        # stream would change its targets).
        rng = np.random.default_rng(self._babble.rng.bit_generator.seed_seq.spawn(1)[0])
        low, high = self._excitation_frames
        self._dither_omega = 2 * np.pi / np.exp(rng.uniform(np.log(low), np.log(high), self.n_joints))
        self._dither_phase = rng.uniform(0.0, 2 * np.pi, self.n_joints)
        self._dither_frame = 0
        self._distance = np.inf  # px from the target at the last command
        self._gain_scale = 1.0  # the overshoot cut's share of the gain (adapt_gain)
        self._last_target: np.ndarray | None = None
        self._errors: deque = deque(maxlen=OVERSHOOT_FRAMES)
        self._cooldown = 0
        self._redefined = False  # whether the user has redefined the explored point
        # The tracker's unconfirmed counts at the end of the last return (``_unconfirmed``).
        self._unconfirmed_base = (0, 0)

    def _start_exploring(self) -> None:
        self.exploring = self.learns
        self.explored_frames = 0
        self._babble.reset()

    # -- what subclasses provide -----------------------------------------------------------
    def point(self, obs: dict) -> np.ndarray:
        """p_self the controller servos, px."""
        raise NotImplementedError

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        """J (2, Nj) px/rad at p_self and its column variances (Nj,) or None."""
        raise NotImplementedError

    def observe(self, obs: dict, redefined: bool) -> None:
        """Learn from the frame (sparse estimators update their J here)."""

    # -- the loop --------------------------------------------------------------------------
    def _informative(self, J: np.ndarray, variance: np.ndarray) -> bool:
        # Relative to J where J is large (a long tool), absolute where it is small (a
        # vacuum head moving a few px a frame, whose J's 20 % is below what the flow's
        # noise lets the filter reach in a few seconds).
        bound = max(self.explore_std * float(np.linalg.norm(J, 2)), np.sqrt(self.explore_var))
        return float(np.max(variance)) < bound**2

    def _near_border(self, obs: dict) -> bool:
        """Whether the point is within ``explore_reach / 2`` of the image border: babbling
        further out would lose it (no flow measures a point out of view)."""
        margin = 0.5 * self.explore_reach * self.image_width
        u, v = self.point(obs)
        return bool(min(u, v, self.image_width - 1 - u, self.image_height - 1 - v) < margin)

    def _size_babbling(self) -> None:
        """The babbling's speed and box from the image gain: a joint step of dq moves the
        point about gain |dq| px, and the babbling moves all joints at once."""
        gain = max(self.image_gain, 1e-6) * np.sqrt(self.n_joints)
        speed = self.explore_image_speed * self.image_width / (gain * self.max_dq)
        self._babble.speed = float(min(self.explore_speed, speed))
        self._babble.spread = float(min(self.explore_spread, self.explore_reach * self.image_width / gain))

    def _dither(self, J: np.ndarray) -> np.ndarray:
        """This frame's dither, rad/frame: unit-RMS cosines scaled to ``excitation`` of the
        image width a frame at the measured image gain (after a redefinition, at the larger of
        it and sigma_max(J)); within ``excitation_radius`` of the target its part in the row
        space of the point's J (J^# J d) fades out."""
        if self.excitation == 0:
            return np.zeros(self.n_joints)
        direction = np.cos(self._dither_omega * self._dither_frame + self._dither_phase) * np.sqrt(
            2 / self.n_joints
        )
        self._dither_frame += 1
        row = damped_pinv(J, self.damping) @ J
        radius = self.excitation_radius * self.image_width
        share = min(1.0, self._distance / radius) if radius > 0 else 1.0
        direction = direction - (1.0 - share) * (row @ direction)
        # The image gain is the explored point's: a point the user redefined may move further
        # per radian (a wrist after a vacuum head), and its own J is then the measure too.
        gain = max(self.image_gain, float(np.linalg.norm(J, 2)) if self._redefined else 0.0, 1e-6)
        return direction * self.excitation * self.image_width / gain

    def dither_jacobian(self, obs: dict, J: np.ndarray) -> np.ndarray:
        """The J whose null space the dither keeps to near the target: the control law's."""
        return J

    def _at_home(self, q: np.ndarray) -> bool:
        """Whether the joints are within the loop closure's reach of the angles at which the
        point was given (true before any observation)."""
        return self._home_q is None or bool(np.max(np.abs(self._home_q - q)) < HOME_TOLERANCE)

    def track_jacobian(self, obs: dict, J: np.ndarray) -> np.ndarray:
        """The J by which the exploration's track is judged (``_track_doubtful``): the control
        law's."""
        return J

    def _track_doubtful(self, obs: dict, J: np.ndarray) -> bool:
        """Whether the point's displacement from where it was given disagrees with what J
        (``track_jacobian``) predicts for the joints' (by more than ``home_check`` of the
        prediction and 1 % of the image width): a track a person took, which the return home
        would find again."""
        if self._home_q is None:
            return False
        predicted = self.track_jacobian(obs, J) @ (self._last_q - self._home_q)
        seen = self.point(obs) - np.asarray(obs["self_point"], np.float64)
        bound = self.home_check * float(np.linalg.norm(predicted)) + 0.01 * self.image_width
        return float(np.linalg.norm(seen - predicted)) > bound

    def _unconfirmed(self) -> bool:
        """Whether the wrapper's tracker has carried the point for ``max_unconfirmed``
        moving frames without its appearance matching, its flow rejected on at least
        ``unconfirmed_rejected`` of them (every learning servo servos its ``p_self_est``)."""
        if not self.max_unconfirmed:
            return False
        count, rejected = self._tracker_counts()
        if count < self._unconfirmed_base[0]:  # the key matched since: the tracker counts afresh
            self._unconfirmed_base = (0, 0)
        count, rejected = count - self._unconfirmed_base[0], rejected - self._unconfirmed_base[1]
        return count >= self.max_unconfirmed and rejected >= self.unconfirmed_rejected * count

    @property
    def tracker(self):
        """The wrapper's ``SelfPointTracker`` (every learning servo servos its ``p_self_est``)."""
        return self.env.get_wrapper_attr("tracker")

    def _tracker_counts(self) -> tuple[int, int]:
        """The tracker's ``unconfirmed`` and ``unconfirmed_rejected``."""
        return self.tracker.unconfirmed, self.tracker.unconfirmed_rejected

    def _start_homing(self) -> bool:
        """Head back to where the point was given (``return_home``); whether the return
        began."""
        if not self.return_home or self._homed >= HOME_MAX_TIMES:
            return False
        if self._at_home(self._last_q):
            return False  # never left
        self.homing, self._home_frames, self._home_still = True, 0, 0
        self._homed += 1
        return True

    def _home(self, obs: dict) -> np.ndarray | None:
        """This frame's action back to the joint targets at which the point was given; None
        once the joints stand still within reach of its angles, or the return is given up."""
        still = np.max(np.abs(obs["joint_delta"])) < HOME_STILL_DQ
        self._home_still = self._home_still + 1 if still and self._at_home(self._last_q) else 0
        self._home_frames += 1
        if self._home_still >= HOME_STILL_FRAMES or self._home_frames > HOME_MAX:
            # Back where the point was given: it is tracked afresh from there, and the frames
            # the tracker carried it without a match so far count no more (where the joints
            # could not get back within the loop closure's reach, its key did not match
            # there, and the count would send the servo straight back).
            self.homing, self.lost, self._frame = False, False, 0
            if self.max_unconfirmed:
                self._unconfirmed_base = self._tracker_counts()
            self.response = self.gain_response = 1.0
            self._last_point = None
            return None
        step = (self._home_target - np.asarray(obs["joint_target"], np.float64)) / self.max_dq
        speed = self._babble.speed if self.home_speed is None else self.home_speed
        return np.clip(step, -speed, speed).astype(self.action_space.dtype)

    def _measure(self, obs: dict, J: np.ndarray) -> None:
        """Update the lag and speed-ratio estimates from the frame just seen."""
        dq = np.asarray(obs["joint_delta"], np.float64)
        point = self.point(obs)
        moved = float(np.linalg.norm(dq))
        if moved > MOVING_DQ and not self.homing:  # the return's slow settling is no servo lag
            lead = np.asarray(obs["joint_target"], np.float64) - obs["joint_pos"]
            if self.lag_model == "ratio":
                self.lag += LAG_SMOOTHING * (min(float(np.linalg.norm(lead)) / moved, MAX_LAG) - self.lag)
            else:
                self._lag_sums *= LAG_FORGET
                self._lag_sums += np.stack([np.ones_like(dq), dq, lead, dq * dq, dq * lead])
                weight, motion, led, motion2, product = self._lag_sums
                spread = float(np.sum(motion2 - motion * motion / weight))
                if spread > LAG_SPREAD * float(weight[0]) * MOVING_DQ**2:
                    slope = float(np.sum(product - motion * led / weight)) / spread
                    self.lag = float(np.clip(slope, 1.0, MAX_LAG))
            predicted = float(np.linalg.norm(J @ dq))
            seen = None if self._last_point is None else float(np.linalg.norm(point - self._last_point))
            if seen is not None and predicted > COMPARE_PX:
                ratio = np.clip(seen / predicted, 0.5, 4.0)
                self.speed_ratio += LAG_SMOOTHING * (ratio - self.speed_ratio)
                self.response += LAG_SMOOTHING * (min(seen / predicted, 4.0) - self.response)
            # The same against the explored gain, where J at the point may have collapsed to
            # the background's: the dither keeps to J's null space within the excitation
            # radius, so only frames further from the target count.
            expected = self.image_gain * moved
            far = self._distance > self.excitation_radius * self.image_width
            counts = self.still_point_test and not self.exploring and far and expected >= COMPARE_PX
            if counts and seen is not None:
                self.gain_response += LAG_SMOOTHING * (min(seen / expected, 1.0) - self.gain_response)
        if self.exploring and moved > GAIN_DQ and self._last_point is not None:
            gain = float(np.linalg.norm(point - self._last_point)) / moved
            # The first measurement replaces the prior; after it, a running estimate that rises
            # faster than it falls: a motion along J's weak direction moves the point less,
            # and the babbling must be slow enough for the strong one.
            weight = 1.0 if not self._gain_seen else (0.5 if gain > self.image_gain else 0.05)
            self.image_gain += weight * (gain - self.image_gain)
            self._gain_seen = True
        self._last_point = point

    def _adapt(self, target: np.ndarray, error: np.ndarray) -> None:
        """Cut the gain where the point overshot its target (the error reversed within
        OVERSHOOT_FRAMES commands, further than OVERSHOOT_PX), let it recover while it does not."""
        if self._last_target is None or not np.array_equal(target, self._last_target):
            self._errors.clear()  # a new target: the error's direction starts afresh
        self._last_target = target
        self._cooldown = max(0, self._cooldown - 1)
        if len(self._errors) == OVERSHOOT_FRAMES:
            before = self._errors[0]
            reversed_ = float(error @ before) < 0 and np.linalg.norm(error) > OVERSHOOT_PX
            if reversed_ and self._cooldown == 0:
                self._gain_scale *= GAIN_CUT
                self._cooldown = OVERSHOOT_FRAMES
            elif not reversed_:
                self._gain_scale = min(1.0, self._gain_scale * GAIN_RECOVER)
        self._errors.append(error.copy())

    def act(self, obs: dict) -> np.ndarray:
        self._last_q = np.asarray(obs["joint_pos"], np.float64)
        self_point = np.asarray(obs["self_point"])
        redefined = self._self_point is not None and not np.array_equal(self_point, self._self_point)
        if self._home_q is None or redefined:  # the point's home: the tracker closes its loop there
            self._home_q = self._last_q.copy()
            self._home_target = np.asarray(obs["joint_target"], np.float64).copy()
            self._homed = 0
        self._self_point = self_point.copy()
        self.observe(obs, redefined)
        if redefined:  # a new point, tracked afresh: a return for the old one ends too
            self.response, self.gain_response, self.lost, self._redefined = 1.0, 1.0, False, True
            self.homing = False
        J, variance = self.jacobian(obs)
        self._measure(obs, J)
        if self.exploring:
            informative = variance is None or self._informative(J, variance)
            done = self.explored_frames >= self.explore_min and informative
            if done or self.explored_frames >= self.explore_max:
                self.exploring = False
                self._frame = 0
                if self._track_doubtful(obs, J):
                    self._start_homing()
            else:
                self.explored_frames += 1
                self._size_babbling()
                if self._near_border(obs):
                    self._babble.recentre()
                return self._babble.act(obs)
        if self.homing:
            action = self._home(obs)
            if action is not None:
                return action
        if self._frame % self.period == 0:
            target = np.asarray(obs["target"], np.float64)
            error = target - self.point(obs)
            if self.adapt_gain:
                self._adapt(target, error)
            self._distance = float(np.linalg.norm(error))
            gain = min(self.gain, LAG_MARGIN / max(self.lag, 1e-9)) * self._gain_scale / self.speed_ratio
            self._rate = gain * damped_pinv(J, self.damping) @ error / self.period
            image_speed = float(np.linalg.norm(J @ self._rate)) * self.speed_ratio
            if image_speed > self.max_image_speed:
                self._rate *= self.max_image_speed / image_speed
            if self._gain_seen:
                joint_speed = float(np.linalg.norm(self._rate)) * self.image_gain
                if joint_speed > self.max_image_speed:
                    self._rate *= self.max_image_speed / joint_speed
            # A point that stopped following the joints by the explored gain, its key unmatched
            # as long (a tool head the floor holds still while the joints move keeps matching).
            still = self.gain_response < LOST_RESPONSE and self.tracker.unmatched >= UNCONFIRMED_FRAMES
            self.lost = self.lost or (
                self.learns and (self.response < LOST_RESPONSE or still or self._unconfirmed())
            )
            if self.lost and self._start_homing():
                action = self._home(obs)
                if action is not None:
                    return action
            if self.lost:
                self._rate = np.zeros(self.n_joints)
        self._frame += 1
        rate = (
            self._rate
            if self.lost or not self.learns
            else self._rate + self._dither(self.dither_jacobian(obs, J))
        )
        limit = self.max_speed
        return np.clip(rate / self.max_dq, -limit, limit).astype(self.action_space.dtype)


class DIJEServo(ImageJacobianServo):
    """The paper's markerless servo: J_self and p_self_est from ``DIJEWrapper``.

    Args:
        env: the task wrapped in ``DIJEWrapper``.
        own_null_space: near the target the dither keeps to the null space of J_self fused
            with the tracked point's own J (``SelfPointTracker.fuse``) instead of J_self's.
            At a thin tool's tip the dense J is off by a third to a half of its size and
            tens of degrees (DIS blends the tip with the background); its null space is then
            not the point's, and the dither wandered the point 2-10 px about its target,
            beyond the success tolerance. The control law keeps J_self: servoing on the
            fused J reached more first targets still, but drove the point further where
            the track was lost (docs/servo.md#persistent-excitation).
        own_track_check: after the exploration the track is judged (``home_check``) by the
            point's own J, which the tracker learns from the track itself
            (``SelfPointTracker.own_jacobian``), instead of J_self. J_self at a thin tip,
            half its size, disagreed with good tracks as much as with lost ones, and the
            servo returned home after most explorations (in traced misses a median 25 frames
            of the first target's 200); the own J's disagreement stays within 1 % of the
            image width on most good tracks and beyond it on the lost ones
            (docs/servo.md#adapting-to-the-tool).
        **kwargs: ``ImageJacobianServo``'s.
    """

    required_keys = ("J_self", "J_self_var", "p_self_est")

    def __init__(
        self, env: gym.Env, own_null_space: bool = True, own_track_check: bool = True, **kwargs
    ) -> None:
        self.own_null_space = bool(own_null_space)
        self.own_track_check = bool(own_track_check)
        super().__init__(env, **kwargs)

    def track_jacobian(self, obs: dict, J: np.ndarray) -> np.ndarray:
        own = self.tracker.own_jacobian
        return J if own is None or not self.own_track_check else own

    def dither_jacobian(self, obs: dict, J: np.ndarray) -> np.ndarray:
        if not self.own_null_space:
            return J
        tracker = self.tracker
        if tracker.fuse_jacobian:  # J_self is fused already
            return J
        return tracker.fuse(J, np.asarray(obs["J_self_var"], np.float64))[0]

    def point(self, obs: dict) -> np.ndarray:
        return np.asarray(obs["p_self_est"], np.float64)

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        return np.asarray(obs["J_self"], np.float64), np.asarray(obs["J_self_var"], np.float64)


class OracleServo(ImageJacobianServo):
    """The upper bound: the simulation's exact J and p_self (privileged; no exploration)."""

    learns = False

    def point(self, obs: dict) -> np.ndarray:
        return self.env.unwrapped.self_point_pixel()

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        return self.env.unwrapped.motion_jacobian(), None
