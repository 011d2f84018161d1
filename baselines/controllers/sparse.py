"""Sparse image-Jacobian servos: one 2 x Nj J learnt at the tracked point, the classical
uncalibrated visual servoing the paper builds on. Both read the tracked point p_self_est of
``DIJEWrapper`` (the same tracker as ``DIJEServo``, so the comparison isolates the Jacobian
estimate) and its displacement between frames.

- ``BroydenServo`` (Hosoda & Asada 1994): J <- J + (dp - J dq)(w * dq)^T / (w^T dq^2 + r),
  the paper's update with a fixed weight vector w instead of a learnt variance.
- ``SparseKalmanServo`` (Qian & Su 2002): a Kalman filter on vec(J) with full covariance:
  measurement dp = H vec(J), H = I_2 kron dq^T.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dije_gym.baselines.controllers.servo import ImageJacobianServo
from dije_gym.validation import check_number


class _SparseServo(ImageJacobianServo):
    required_keys = ("p_self_est",)

    def reset(self) -> None:
        self._previous: np.ndarray | None = None
        self._reset_estimate()
        super().reset()

    def point(self, obs: dict) -> np.ndarray:
        return np.asarray(obs["p_self_est"], np.float64)

    def observe(self, obs: dict, redefined: bool) -> None:
        p = np.asarray(obs["p_self_est"], np.float64)
        if redefined:  # J learnt for another point: start again
            self._reset_estimate()
            self._start_exploring()
        elif self._previous is not None:
            self.learn(p - self._previous, np.asarray(obs["joint_delta"], np.float64))
        self._previous = p


class BroydenServo(_SparseServo):
    """Broyden update with fixed weights ``w`` ((px/rad)^2) and ``r`` (px^2); it has no
    variance, so it explores ``explore_min`` frames."""

    def __init__(self, env: gym.Env, w: float = 1e4, r: float = 1.0, **kwargs) -> None:
        self.w = check_number("w", w, "(px/rad)^2")
        self.r = check_number("r", r, "px^2")
        super().__init__(env, **kwargs)

    def _reset_estimate(self) -> None:
        self.J = np.zeros((2, self.n_joints))

    def learn(self, dp: np.ndarray, dq: np.ndarray) -> None:
        """Broyden's secant update from one observed motion: afterwards J dq = dp."""
        self.J += np.outer(dp - self.J @ dq, self.w * dq) / (self.w * dq @ dq + self.r)

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        return self.J, None


class SparseKalmanServo(_SparseServo):
    """Kalman filter on vec(J) (u row, then v row) with full covariance: initial variance
    ``p0``, process noise ``q`` per frame ((px/rad)^2) and measurement noise ``r`` (px^2), in
    ``DenseJacobianEstimator``'s units and defaults."""

    def __init__(self, env: gym.Env, q: float = 100.0, r: float = 1.0, p0: float = 1e4, **kwargs) -> None:
        self.q = check_number("q", q, "(px/rad)^2 per frame", allow_low=True)
        self.r = check_number("r", r, "px^2")
        self.p0 = check_number("p0", p0, "(px/rad)^2")
        super().__init__(env, **kwargs)

    def _reset_estimate(self) -> None:
        m = 2 * self.n_joints
        self.x = np.zeros(m)
        self.P = self.p0 * np.eye(m)

    def learn(self, dp: np.ndarray, dq: np.ndarray) -> None:
        """One Kalman step of the point's J from an observed motion dp (px) over dq (rad)."""
        H = np.kron(np.eye(2), dq[None])  # (2, 2 Nj)
        P = self.P + self.q * np.eye(len(self.x))
        S = H @ P @ H.T + self.r * np.eye(2)
        K = P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (dp - H @ self.x)
        self.P = (np.eye(len(self.x)) - K @ H) @ P
        self.P = 0.5 * (self.P + self.P.T)

    @property
    def J(self) -> np.ndarray:
        return self.x.reshape(2, self.n_joints)

    def jacobian(self, obs: dict) -> tuple[np.ndarray, np.ndarray | None]:
        # Per joint, the larger of the u and v rows' variances (the dense estimator's p is one
        # variance per joint shared by both rows): the same exploration test as DIJEServo.
        diag = np.diag(self.P).reshape(2, self.n_joints)
        return self.J, diag.max(axis=0)
