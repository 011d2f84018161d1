"""Motion families of the arm: the motions the estimator is measured under (``bench estimator
--motions``).

Every family is a policy with ``reset()`` / ``act(obs)``, seeded by its own generator and built
by ``make_motion(name, env, seed, **params)``:

| family | motion | parameters |
|---|---|---|
| `babble` | random joint targets re-drawn every `period` frames in a `spread` rad box around the start, approached at `speed` of `max_dq` (the servo's exploration) | period 15, spread 0.15, speed 0.3 |
| `fast` | the same at full speed in a 0.4 rad box | period 15, spread 0.4, speed 1.0 |
| `sines` | each active joint the start angle plus a sum of `n_sines` sines of random frequency (periods in `period` s) and phase, total amplitude `amplitude` rad, speed-capped at `speed` | amplitude 0.15, period (1, 4) s, n_sines 3, speed 1.0 |
| `ou` | an Ornstein-Uhlenbeck random walk in joint velocity (correlation time `tau` s, stationary speed `sigma` rad/s), reflected at `spread` rad from the start | tau 0.5, sigma 0.15, spread 0.2 |
| `servo` | the DIJE servo itself on a ``DIJEWrapper`` of the env, a new target every `retarget_every` frames (set on the env) | the servo's own arguments |
| `steps` | one joint at a time: a random joint moves at `speed` of `max_dq` in a random direction for `period` frames (turning back at `spread` rad from its start), the others still | period 30, speed 0.4, spread 0.2 |
| `pausego` | babbling with holds: a random target in a `spread` rad box approached at `speed` for `move` frames, then `hold` frames still | move 30, hold 30, spread 0.15, speed 0.3 |
| `random` | uniformly random actions every frame (what an RL agent starts with) | - |

A user's own motion is any callable ``factory(env, seed) -> policy`` passed where a family name
goes (``bench estimator --motions package.module:factory`` on the command line; a module in
the folder the command runs from is found too, and a change to its file runs the benchmark's
jobs anew).
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from dije_gym.baselines.controllers.babble import MotorBabbling
from dije_gym.baselines.controllers.random_policy import RandomPolicy
from dije_gym.seeding import policy_rng
from dije_gym.validation import check_count, check_number


def _start_and_limits(env: gym.Env, obs: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = env.unwrapped
    q = np.asarray(obs["joint_pos"], np.float64)
    low, high = u.physics.joint_range(u.active_joints).T
    return q.copy(), low, high


def _action(env: gym.Env, target: np.ndarray, q: np.ndarray, speed: float) -> np.ndarray:
    """The action that moves the joints from ``q`` towards ``target`` at most ``speed`` max_dq."""
    max_dq = float(env.unwrapped.max_dq)
    return np.clip((target - q) / max_dq, -speed, speed).astype(env.action_space.dtype)


class _FromStart:
    """A motion about the joint angles it finds at its first action after ``reset()``."""

    env: gym.Env
    _seed: int | None

    def reset(self) -> None:
        self.rng = policy_rng(self.env, self._seed, type(self).__name__)
        self._start: np.ndarray | None = None
        self._frame = 0


class SineMotion(_FromStart):
    """Each active joint the start angle plus a sum of sines of random frequency and phase.

    Args:
        env: the (possibly wrapped) task.
        seed: seed of the motion's generator.
        amplitude: the sum of a joint's sine amplitudes, rad (each is a random share of it).
        period: (shortest, longest) period of a sine, s.
        n_sines: sines per joint.
        speed: the largest action, as a fraction of ``max_dq`` per frame.
    """

    def __init__(
        self,
        env: gym.Env,
        seed: int | None = None,
        amplitude: float = 0.15,
        period: tuple[float, float] = (1.0, 4.0),
        n_sines: int = 3,
        speed: float = 1.0,
    ) -> None:
        self.env, self._seed = env, seed
        self.amplitude = check_number("amplitude", amplitude, "rad")
        self.period = (check_number("period[0]", period[0], "s"), check_number("period[1]", period[1], "s"))
        if self.period[0] > self.period[1]:
            raise ValueError(f"period must be (shortest, longest), got {period!r}")
        self.n_sines = check_count("n_sines", n_sines, "sines")
        self.speed = check_number("speed", speed, "fraction of max_dq")
        self.dt = 1.0 / float(env.unwrapped.metadata["render_fps"])
        self.reset()

    def act(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["joint_pos"], np.float64)
        if self._start is None:
            self._start, low, high = _start_and_limits(self.env, obs)
            shape = (len(q), self.n_sines)
            share = self.rng.dirichlet(np.ones(self.n_sines), size=len(q))
            self._amp = self.amplitude * share
            self._freq = 1.0 / self.rng.uniform(self.period[0], self.period[1], shape)
            self._phase = self.rng.uniform(0, 2 * np.pi, shape)
            # Start where the sines are: an offset so that the motion begins at the start angle.
            self._offset = -np.sum(self._amp * np.sin(self._phase), axis=1)
            self._low, self._high = low, high
        self._frame += 1
        t = self._frame * self.dt
        wave = np.sum(self._amp * np.sin(2 * np.pi * self._freq * t + self._phase), axis=1)
        target = np.clip(self._start + self._offset + wave, self._low, self._high)
        return _action(self.env, target, q, self.speed)


class OUMotion:
    """An Ornstein-Uhlenbeck random walk in joint velocity, reflected at a box around the start.

    dv = -v / tau dt + sigma sqrt(2 / tau) dW per joint (stationary speed std ``sigma``).

    Args:
        env: the (possibly wrapped) task.
        seed: seed of the motion's generator.
        tau: velocity correlation time, s.
        sigma: stationary standard deviation of the joint speed, rad/s.
        spread: half-width of the box around the start angles, rad.
    """

    def __init__(
        self,
        env: gym.Env,
        seed: int | None = None,
        tau: float = 0.5,
        sigma: float = 0.15,
        spread: float = 0.2,
    ) -> None:
        self.env, self._seed = env, seed
        self.tau = check_number("tau", tau, "s")
        self.sigma = check_number("sigma", sigma, "rad/s")
        self.spread = check_number("spread", spread, "rad")
        self.dt = 1.0 / float(env.unwrapped.metadata["render_fps"])
        self.reset()

    def reset(self) -> None:
        self.rng = policy_rng(self.env, self._seed, type(self).__name__)
        self._start: np.ndarray | None = None

    def act(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["joint_pos"], np.float64)
        if self._start is None:
            self._start, low, high = _start_and_limits(self.env, obs)
            self._low = np.maximum(self._start - self.spread, low)
            self._high = np.minimum(self._start + self.spread, high)
            self._target = self._start.copy()
            self._velocity = np.zeros_like(q)
        decay = np.exp(-self.dt / self.tau)
        noise = self.rng.standard_normal(q.shape)
        self._velocity = decay * self._velocity + self.sigma * np.sqrt(1 - decay**2) * noise
        target = self._target + self._velocity * self.dt
        # Reflect at the box: the velocity turns back, the target mirrors into the box.
        over, under = target > self._high, target < self._low
        target = np.where(over, 2 * self._high - target, np.where(under, 2 * self._low - target, target))
        self._velocity = np.where(over | under, -self._velocity, self._velocity)
        self._target = target
        return _action(self.env, target, q, 1.0)


class JointSteps(_FromStart):
    """One joint at a time: a random joint moves at constant speed, the others stand still.

    Every ``period`` frames a joint and a direction are drawn; the joint turns back where it
    comes ``spread`` rad from its start angle. Each segment excites one direction of the joint
    space only, for a second at the defaults.

    Args:
        env: the (possibly wrapped) task.
        seed: seed of the motion's generator.
        period: frames a joint moves before the next is drawn.
        speed: the moving joint's action, as a fraction of ``max_dq`` per frame.
        spread: how far a joint may move from its start angle, rad.
    """

    def __init__(
        self, env: gym.Env, seed: int | None = None, period: int = 30, speed: float = 0.4, spread: float = 0.2
    ) -> None:
        self.env, self._seed = env, seed
        self.period = check_count("period", period, "frames")
        self.speed = check_number("speed", speed, "fraction of max_dq")
        if self.speed > 1:
            raise ValueError(f"speed must be in (0, 1] of max_dq, got {speed!r}")
        self.spread = check_number("spread", spread, "rad")
        self.reset()

    def act(self, obs: dict) -> np.ndarray:
        q = np.asarray(obs["joint_pos"], np.float64)
        if self._start is None:
            self._start, self._low, self._high = _start_and_limits(self.env, obs)
        if self._frame % self.period == 0:
            self._joint = int(self.rng.integers(len(q)))
            self._sign = float(self.rng.choice((-1.0, 1.0)))
        self._frame += 1
        j = self._joint
        # Turn back only while heading out: the position servo lags its command, so a test on
        # both ways would flip the sign every frame at the bound and the joint would stand.
        outward = (q[j] - self._start[j]) * self._sign > self.spread
        limit = self._high[j] if self._sign > 0 else self._low[j]
        if outward or (limit - q[j]) * self._sign < self.speed * float(self.env.unwrapped.max_dq):
            self._sign = -self._sign
        action = np.zeros(len(q), self.env.action_space.dtype)
        action[j] = self._sign * self.speed
        return action


class PauseAndGo:
    """Babbling with holds: ``move`` frames towards a random target, then ``hold`` frames still.

    Each hold is an arm stopping and starting again, so the label must survive many stops,
    not the one at an episode's end.

    Args:
        env: the (possibly wrapped) task.
        seed: seed of the motion's generator.
        move: frames spent approaching a target.
        hold: frames of stillness (zero actions) after it.
        spread: half-width of the target box around the start angles, rad.
        speed: the largest action while moving, as a fraction of ``max_dq`` per frame.
    """

    def __init__(
        self,
        env: gym.Env,
        seed: int | None = None,
        move: int = 30,
        hold: int = 30,
        spread: float = 0.15,
        speed: float = 0.3,
    ) -> None:
        self.move = check_count("move", move, "frames")
        self.hold = check_count("hold", hold, "frames")
        self._babble = MotorBabbling(env, seed=seed, period=self.move + self.hold, spread=spread, speed=speed)
        self.reset()

    def reset(self) -> None:
        self._babble.reset()
        self._frame = 0

    def act(self, obs: dict) -> np.ndarray:
        action = self._babble.act(obs)
        self._frame += 1
        if (self._frame - 1) % (self.move + self.hold) >= self.move:
            action = np.zeros_like(action)
        return action


def _random(env: gym.Env, seed: int | None = None) -> RandomPolicy:
    return RandomPolicy(env, seed=seed)


def _servo(env: gym.Env, seed: int | None = None, **kwargs: Any):
    from dije_gym.baselines.controllers.servo import DIJEServo

    return DIJEServo(env, seed=seed, **kwargs)


def _babble(env: gym.Env, seed: int | None = None, **kwargs: Any) -> MotorBabbling:
    return MotorBabbling(env, seed=seed, **{"period": 15, "spread": 0.15, "speed": 0.3, **kwargs})


def _fast(env: gym.Env, seed: int | None = None, **kwargs: Any) -> MotorBabbling:
    return MotorBabbling(env, seed=seed, **{"period": 15, "spread": 0.4, "speed": 1.0, **kwargs})


MOTIONS: dict[str, Callable[..., Any]] = {
    "babble": _babble,
    "sines": SineMotion,
    "ou": OUMotion,
    "servo": _servo,
    "fast": _fast,
    "steps": JointSteps,
    "pausego": PauseAndGo,
    "random": _random,
}
# Families that act through ``DIJEWrapper``'s observations (the env must be wrapped).
WRAPPED_MOTIONS = ("servo",)


def _import_user_module(module: str):
    """``module``, looked up on the path and then in the folder the command runs from (as
    ``python -m`` would; a console script's path lacks it). That folder goes to the end of
    ``sys.path``, where spawned benchmark workers find it too and it shadows nothing."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        top = module.partition(".")[0]
        here = os.getcwd()
        local = os.path.exists(os.path.join(here, f"{top}.py")) or os.path.isdir(os.path.join(here, top))
        if err.name != top or not local or here in sys.path:
            raise
        sys.path.append(here)
        return importlib.import_module(module)


def resolve_motion(name: str | Callable[..., Any]) -> Callable[..., Any]:
    """A family name, ``"package.module:factory"``, or a callable ``factory(env, seed, **params)``."""
    if callable(name):
        return name
    if name in MOTIONS:
        return MOTIONS[name]
    if isinstance(name, str) and ":" in name:
        module, _, attr = name.partition(":")
        try:
            factory = getattr(_import_user_module(module), attr)
        except (ImportError, AttributeError) as err:
            raise ValueError(f"cannot load the motion {name!r}: {err}") from None
        if not callable(factory):
            raise ValueError(f"the motion {name!r} is not callable")
        return factory
    raise ValueError(f"unknown motion {name!r}; valid: {', '.join(MOTIONS)} or 'package.module:factory'")


def make_motion(name: str | Callable[..., Any], env: gym.Env, seed: int | None = None, **params: Any):
    """The motion policy ``name`` (see ``resolve_motion``) on ``env``, seeded; bad parameter
    names raise ValueError."""
    factory = resolve_motion(name)
    try:
        return factory(env, seed=seed, **params)
    except TypeError as err:
        raise ValueError(f"bad parameters {params} for the motion {name!r}: {err}") from None
