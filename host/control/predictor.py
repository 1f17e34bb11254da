"""Predictive model (eq. 9), feedback compensation (eq. 10) and the delay-aware predictor.

- `predict`: eq. (9), one step of the exact unicycle arc with the current (V, omega).
- `compensate`: eq. (10) read literally, Y_c(k+1) = Y_m(k+1) + [Y(k) - Y_m(k)], additive
  in (x, y, theta) with theta wrapped.
- `CommandHistory` + `rollout`: the delay-aware (Smith-predictor) reading. The controller
  records every wheel command it returns, with its issue time and the wheel speeds a
  noise-free copy of the robot model (clip, motor lag, acceleration limit) would have at
  that time. `rollout` starts at the measured pose at its capture time and integrates the
  model's motion under the commands actually sent since then, up to a target time
  (eq. 10 in SE(2): measured pose composed with the model's motion since the capture).

All arrays are per robot (first axis N). Times in seconds, wheel speeds in rad/s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from host.control.kinematics import unicycle_step, wheels_to_body, wrap_angle
from simbot.model import RobotParams, wheel_response

FloatArray = NDArray[np.float64]


def predict(pose: FloatArray, v: FloatArray, omega: FloatArray, period_s: float) -> FloatArray:
    """Eq. (9): Y_m(k+1) from Y(k) (N, 3) with constant (v, omega) (N,) for one period."""
    return unicycle_step(pose, v, omega, period_s)


def compensate(y_m_next: FloatArray, y_meas: FloatArray, y_m_now: FloatArray) -> FloatArray:
    """Eq. (10): Y_c(k+1) = Y_m(k+1) + [Y(k) - Y_m(k)] (theta differences wrapped)."""
    out = y_m_next + (y_meas - y_m_now)
    out[..., 2] = wrap_angle(y_m_next[..., 2] + wrap_angle(y_meas[..., 2] - y_m_now[..., 2]))
    return out


class CommandHistory:
    """Bounded per-robot ring of issued wheel commands, vectorised over robots.

    All robots share the write position and the issue times (one column per control
    step). Besides each command it keeps the model's wheel speeds at the issue time and
    the model's dead-reckoned pose ("odometry", an arbitrary per-robot frame) there, so a
    rollout over any number of recorded commands costs O(N), not O(N x history).
    """

    def __init__(self, n_robots: int, capacity: int, robot: RobotParams) -> None:
        if capacity < 2:
            raise ValueError("capacity must be >= 2")
        self.n = n_robots
        self.capacity = capacity
        self.robot = robot
        self.t = np.full(capacity, np.nan)  # shared issue times
        self.cmd = np.zeros((n_robots, capacity, 2))  # wheel commands (left, right)
        self.wheels = np.zeros((n_robots, capacity, 2))  # model wheel speeds at issue time
        self.odom = np.zeros((n_robots, capacity, 3))  # model pose at issue time
        self.head = 0  # next column to write
        self.count = 0
        self.valid_from = np.full(n_robots, -np.inf)  # history before this time is unknown
        self.fresh = np.ones(n_robots, dtype=bool)  # no command recorded since reset

    def reset(self, mask: NDArray[np.bool_]) -> None:
        """Forget the commands of the robots in `mask` (the model then starts at rest)."""
        mask = np.asarray(mask, dtype=bool)
        self.fresh |= mask
        self.cmd[mask] = 0.0
        self.wheels[mask] = 0.0

    def _last(self) -> int:
        return (self.head - 1) % self.capacity

    def record(self, t: float, wheel_cmd: FloatArray) -> None:
        """Append the command (N, 2) issued at time t (s, increasing) for every robot."""
        cmd = np.asarray(wheel_cmd, dtype=float).reshape(self.n, 2)
        c = self.head
        if self.count:
            j = self._last()
            dt = t - self.t[j]
            w0, c0, p0 = self.wheels[:, j], self.cmd[:, j], self.odom[:, j]
            w1 = wheel_response(w0, c0, dt, self.robot)
            p1 = _arc(p0, w0, w1, dt, self.robot)
            w1[self.fresh] = 0.0
        else:
            w1 = np.zeros((self.n, 2))
            p1 = np.zeros((self.n, 3))
        self.valid_from[self.fresh] = t
        self.fresh[:] = False
        self.t[c] = t
        self.cmd[:, c] = cmd
        self.wheels[:, c] = w1
        self.odom[:, c] = p1
        self.head = (c + 1) % self.capacity
        self.count += 1

    def ordered(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(t (N, H), cmd (N, H, 2), wheels (N, H, 2)), oldest first; NaN t = unknown."""
        idx = (self.head + np.arange(self.capacity)) % self.capacity
        t = np.broadcast_to(self.t[idx], (self.n, self.capacity)).copy()
        t[(t < self.valid_from[:, None]) | self.fresh[:, None]] = np.nan
        return t, self.cmd[:, idx], self.wheels[:, idx]

    def odometry_at(self, tq: FloatArray) -> FloatArray:
        """Model odometry poses (M, 3) at times tq (M,) for robots i = m mod N, within the
        recorded span (earlier times are clamped to the oldest known command, later ones
        extrapolate the newest command)."""
        n_rec = min(self.count, self.capacity)
        idx = (self.head - n_rec + np.arange(n_rec)) % self.capacity
        ts = self.t[idx]
        rows = np.arange(tq.shape[0]) % self.n
        tq = np.maximum(np.maximum(tq, self.valid_from[rows]), ts[0])
        k = np.searchsorted(ts, tq, side="right") - 1
        col = idx[np.minimum(np.maximum(k, 0), n_rec - 1)]
        dt = tq - self.t[col]
        w0, c0 = self.wheels[rows, col], self.cmd[rows, col]
        w1 = _response(w0, c0, dt, self.robot)
        return _arc(self.odom[rows, col], w0, w1, dt, self.robot)


def _response(w: FloatArray, cmd: FloatArray, dt: FloatArray, robot: RobotParams) -> FloatArray:
    """Noise-free wheel response over per-robot durations dt (N,)."""
    return wheel_response(w, cmd, dt[..., None], robot)


def _arc(
    pose: FloatArray, w0: FloatArray, w1: FloatArray, dt: float | FloatArray, robot: RobotParams
) -> FloatArray:
    """Pose after dt moving with the mean of wheel speeds w0 and w1 (exact arc, eq. 9)."""
    mean = 0.5 * (w0 + w1)
    v, om = wheels_to_body(mean[..., 0], mean[..., 1], robot.wheel_radius, robot.wheel_base)
    return unicycle_step(pose, v, om, dt)


def rollout(
    history: CommandHistory, pose: FloatArray, t_capture: FloatArray, t_target: float
) -> FloatArray:
    """Predicted pose (N, 3) at t_target from the measured pose (N, 3) taken at t_capture (N,).

    The model's motion between t_capture and t_target under the commands actually sent
    (wheel lag and acceleration limit included; the newest command is taken to hold until
    t_target) is composed onto the measured pose: Y_c = Y(k) (+) [O(t_target) (-) O(t_capture)],
    the SE(2) form of eq. (10) with the model odometry O as Y_m. Robots without history keep
    the measured pose; motion before the oldest remembered command (or before a reset) is
    taken as none.
    """
    pose = np.asarray(pose, dtype=float)
    if history.count == 0:
        return pose.copy()
    n = history.n
    tc = np.minimum(np.asarray(t_capture, dtype=float), t_target)
    both = history.odometry_at(np.concatenate([tc, np.full(n, float(t_target))]))
    p_c, p_t = both[:n], both[n:]
    dx, dy = p_t[:, 0] - p_c[:, 0], p_t[:, 1] - p_c[:, 1]
    c, s = np.cos(p_c[:, 2]), np.sin(p_c[:, 2])
    lx, ly = c * dx + s * dy, -s * dx + c * dy  # motion in the model's body frame at t_capture
    cm, sm = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    out = np.empty_like(pose)
    out[:, 0] = pose[:, 0] + cm * lx - sm * ly
    out[:, 1] = pose[:, 1] + sm * lx + cm * ly
    out[:, 2] = wrap_angle(pose[:, 2] + (p_t[:, 2] - p_c[:, 2]))
    fresh = history.fresh
    out[fresh] = pose[fresh]
    return out
