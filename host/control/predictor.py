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

from host.control.kinematics import arc_displacement, unicycle_step, wheels_to_body, wrap_angle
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

    All robots share the write position (one column per control step); rows that were
    reset hold NaN times and are ignored. `capacity` entries cover capacity * period s.
    """

    def __init__(self, n_robots: int, capacity: int, robot: RobotParams) -> None:
        if capacity < 2:
            raise ValueError("capacity must be >= 2")
        self.n = n_robots
        self.capacity = capacity
        self.robot = robot
        self.t = np.full((n_robots, capacity), np.nan)  # issue times
        self.cmd = np.zeros((n_robots, capacity, 2))  # wheel commands (left, right)
        self.wheels = np.zeros((n_robots, capacity, 2))  # model wheel speeds at issue time
        self.head = 0  # next column to write
        self._last_t = np.full(n_robots, np.nan)
        self._last_cmd = np.zeros((n_robots, 2))
        self._last_wheels = np.zeros((n_robots, 2))

    def reset(self, mask: NDArray[np.bool_]) -> None:
        """Forget the commands of the robots in `mask` (the model then starts at rest)."""
        mask = np.asarray(mask, dtype=bool)
        self.t[mask] = np.nan
        self.cmd[mask] = 0.0
        self.wheels[mask] = 0.0
        self._last_t[mask] = np.nan
        self._last_cmd[mask] = 0.0
        self._last_wheels[mask] = 0.0

    def model_wheels(self, t: float) -> FloatArray:
        """Model wheel speeds (N, 2) at time t (>= the last issue time)."""
        dt = np.nan_to_num(t - self._last_t, nan=0.0)
        return _response(self._last_wheels, self._last_cmd, dt, self.robot)

    def record(self, t: float, wheel_cmd: FloatArray) -> None:
        """Append the command (N, 2) issued at time t for every robot."""
        w = self.model_wheels(t)
        c = self.head
        self.t[:, c] = t
        self.cmd[:, c] = wheel_cmd
        self.wheels[:, c] = w
        self.head = (c + 1) % self.capacity
        self._last_t[:] = t
        self._last_cmd = np.array(wheel_cmd, dtype=float)
        self._last_wheels = w

    def ordered(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(t (N, H), cmd (N, H, 2), wheels (N, H, 2)), oldest first."""
        idx = (self.head + np.arange(self.capacity)) % self.capacity
        return self.t[:, idx], self.cmd[:, idx], self.wheels[:, idx]


def _response(w: FloatArray, cmd: FloatArray, dt: FloatArray, robot: RobotParams) -> FloatArray:
    """Noise-free wheel response over per-element durations dt (broadcast on the last axis)."""
    return wheel_response(w, cmd, dt[..., None], robot)


def rollout(
    history: CommandHistory, pose: FloatArray, t_capture: FloatArray, t_target: float
) -> FloatArray:
    """Predicted pose (N, 3) at t_target from the measured pose (N, 3) taken at t_capture (N,).

    Integrates the model through every recorded command interval overlapping
    [t_capture, t_target] (the newest command is taken to hold until t_target). On each
    interval the wheel speeds follow the model (lag + acceleration limit); the pose moves
    along the exact arc with the interval's mean body velocity. Robots without history
    (or t_capture after t_target) keep the measured pose.
    """
    robot = history.robot
    t, cmd, wheels = history.ordered()  # (N, H)
    t_next = np.concatenate([t[:, 1:], np.full((t.shape[0], 1), np.inf)], axis=1)
    t_next = np.where(np.isnan(t_next), np.inf, t_next)
    tc = np.asarray(t_capture, dtype=float)[:, None]
    a = np.maximum(t, tc)
    b = np.minimum(t_next, t_target)
    valid = np.isfinite(t) & (b > a)
    a = np.where(valid, a, 0.0)
    b = np.where(valid, b, 0.0)
    t0 = np.where(valid, t, 0.0)
    w_a = _response(wheels, cmd, a - t0, robot)
    w_b = _response(wheels, cmd, b - t0, robot)
    mean = 0.5 * (w_a + w_b)
    v, om = wheels_to_body(mean[..., 0], mean[..., 1], robot.wheel_radius, robot.wheel_base)
    dt = b - a
    v = np.where(valid, v, 0.0)
    om = np.where(valid, om, 0.0)
    dth = om * dt
    theta0 = pose[:, 2:3] + np.cumsum(dth, axis=1) - dth  # heading at each interval start
    dx, dy, _ = arc_displacement(theta0, v, om, dt)
    out = np.array(pose, dtype=float, copy=True)
    out[:, 0] += dx.sum(axis=1)
    out[:, 1] += dy.sum(axis=1)
    out[:, 2] = wrap_angle(pose[:, 2] + dth.sum(axis=1))
    return out
