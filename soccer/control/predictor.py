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

import math

import numpy as np
from numpy.typing import NDArray

from soccer.control import kernels
from soccer.kernel.kinematics import unicycle_step, wrap_angle
from soccer.kernel.robot import RobotParams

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

    def __init__(
        self, n_robots: int, capacity: int, robot: RobotParams, substeps: int = 1
    ) -> None:
        if capacity < 2:
            raise ValueError("capacity must be >= 2")
        if substeps < 1:
            raise ValueError("substeps must be >= 1")
        self.substeps = int(substeps)  # integration sub-steps of the model per interval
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
        r = robot
        # the model's constants as `_response` and `_arc` compute them, for the kernels
        # (soccer/control/kernels.py): sub-steps, -1/tau (0: no lag), accel limit in wheel
        # rad/s^2, v and dtheta per summed wheel speed
        self.model = (self.substeps, -1.0 / r.motor_tau if r.motor_tau > 0.0 else 0.0,
                      r.max_accel / r.wheel_radius, 0.25 * r.wheel_radius,
                      0.5 * r.wheel_radius / r.wheel_base)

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
        if self.count:  # the model's state at t: column c from the last one (kernels.py)
            j = self._last()
            kernels.record_step(self.wheels, self.cmd, self.odom, j, c, float(t - self.t[j]),
                                self.fresh, *self.model)
        else:
            self.wheels[:, c] = 0.0
            self.odom[:, c] = 0.0
        self.valid_from[self.fresh] = t
        self.fresh[:] = False
        self.t[c] = t
        self.cmd[:, c] = cmd
        self.head = (c + 1) % self.capacity
        self.count += 1

    def expire(self, t: float, hold_s: float, step_s: float) -> bool:
        """At time t, a newest command older than `hold_s` (s) no longer drives the robots.

        The radio resends the newest command every tick for its `stale_ms`, then sends
        STOP and the robots ramp down (a robot without a radio does the same on its own
        watchdog). After a stall of the control host the robots therefore stood still
        while the model, extrapolating the newest command, would have them roll on.
        Records what the robots got instead: that command again every `step_s` until its
        time + hold_s, then zero every `step_s` until the model's wheels have stopped (or
        t), so every interval is one the model integrates well. Returns True when it
        recorded; hold_s <= 0: never."""
        if self.count == 0 or not (hold_s > 0.0 and step_s > 0.0):
            return False
        j = self._last()
        t0 = float(self.t[j])
        if t < t0 + hold_s:  # (every tick: the cheap test first)
            return False
        cmd = self.cmd[:, j].copy()
        if not bool(np.any(cmd != 0.0)):
            return False
        r = self.robot
        settle = r.max_wheel_speed * r.wheel_radius / r.max_accel + 5.0 * r.motor_tau
        step = max(step_s, (hold_s + settle) / max(self.capacity - 4, 1))
        held = np.arange(t0 + step, t0 + hold_s - 1e-9, step)
        stopped = t0 + hold_s + step * np.arange(int(math.ceil(settle / step)) + 1)
        zero = np.zeros((self.n, 2))
        for tk in held:
            self.record(float(tk), cmd)
        for tk in stopped[stopped <= t]:
            self.record(float(tk), zero)
        return True

    def ordered(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(t (N, H), cmd (N, H, 2), wheels (N, H, 2)), oldest first; NaN t = unknown."""
        idx = (self.head + np.arange(self.capacity)) % self.capacity
        t = np.broadcast_to(self.t[idx], (self.n, self.capacity)).copy()
        t[(t < self.valid_from[:, None]) | self.fresh[:, None]] = np.nan
        return t, self.cmd[:, idx], self.wheels[:, idx]

    def odometry_at(self, tq: FloatArray) -> FloatArray:
        """Model odometry poses (M, 3) at times tq (M,) for robots i = m mod N, within the
        recorded span (earlier times are clamped to the oldest known command, later ones
        extrapolate the newest command). Compiled (`kernels.odometry_at`); the numpy
        statement of the same is `odometry_at_numpy`."""
        return kernels.odometry_at(self.t, self.head, self.count, self.valid_from, self.wheels,
                                   self.cmd, self.odom, np.ascontiguousarray(tq, dtype=float),
                                   *self.model)

    def speed_at(self, t: float) -> FloatArray:
        """The model's forward speed (N,) m/s at time t (s) at or after the newest command
        (which is taken to hold until t); 0 for robots with no command since a reset."""
        if self.count == 0:
            return np.zeros(self.n)
        j = self._last()
        dt = max(float(t - self.t[j]), 0.0)
        w = self._advance(self.wheels[:, j], self.cmd[:, j], self.odom[:, j], dt)[0]
        v = (0.5 * self.robot.wheel_radius) * (w[:, 0] + w[:, 1])
        v[self.fresh] = 0.0
        return v

    def odometry_at_numpy(self, tq: FloatArray) -> FloatArray:
        """`odometry_at` in numpy (the reference the kernel is tested against)."""
        n_rec = min(self.count, self.capacity)
        idx = (self.head - n_rec + np.arange(n_rec)) % self.capacity
        ts = self.t[idx]
        rows = np.arange(tq.shape[0]) % self.n
        tq = np.maximum(np.maximum(tq, self.valid_from[rows]), ts[0])
        k = np.searchsorted(ts, tq, side="right") - 1
        col = idx[np.minimum(np.maximum(k, 0), n_rec - 1)]
        dt = tq - self.t[col]
        return self._advance(self.wheels[rows, col], self.cmd[rows, col], self.odom[rows, col],
                             dt)[1]

    def _advance(
        self, w: FloatArray, cmd: FloatArray, pose: FloatArray, dt: float | FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Model (wheel speeds, odometry pose) after dt (scalar or per row) under `cmd`, in
        `substeps` equal sub-steps (trapezoidal wheel speeds over each, exact arcs)."""
        n_sub = self.substeps
        if np.ndim(dt) == 0:
            h = np.full(w.shape[0], float(dt) / n_sub)  # (cheaper than broadcast_to)
        else:
            h = np.asarray(dt, dtype=float) / n_sub
        for _ in range(n_sub):
            w1 = _response(w, cmd, h, self.robot)
            pose = _arc(pose, w, w1, h, self.robot)
            w = w1
        return w, pose


def _response(w: FloatArray, cmd: FloatArray, dt: FloatArray, robot: RobotParams) -> FloatArray:
    """Noise-free wheel response over per-robot durations dt (N,) (wheel_response for
    recorded commands, which are finite and already within the wheel limit)."""
    d = dt[:, None]
    step = cmd - w
    if robot.motor_tau > 0.0:
        step = step * (1.0 - np.exp(d * (-1.0 / robot.motor_tau)))
    lim = d * (robot.max_accel / robot.wheel_radius)
    return w + np.minimum(np.maximum(step, -lim), lim)


def _arc(
    pose: FloatArray, w0: FloatArray, w1: FloatArray, dt: float | FloatArray, robot: RobotParams
) -> FloatArray:
    """Pose after dt moving with the mean of wheel speeds w0 and w1 (exact arc, eq. 9).

    Odometry headings are left unwrapped (only differences of them are used)."""
    ws = w0 + w1  # twice the mean wheel speeds
    v = (0.25 * robot.wheel_radius) * (ws[:, 0] + ws[:, 1])
    dth = ((0.5 * robot.wheel_radius / robot.wheel_base) * dt) * (ws[:, 1] - ws[:, 0])
    half = 0.5 * dth
    safe = np.where(half == 0.0, 1e-300, half)
    chord = v * dt * np.where(half == 0.0, 1.0, np.sin(safe) / safe)
    mid = pose[:, 2] + half
    out = np.empty_like(pose)
    out[:, 0] = pose[:, 0] + chord * np.cos(mid)
    out[:, 1] = pose[:, 1] + chord * np.sin(mid)
    out[:, 2] = pose[:, 2] + dth
    return out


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
    h = history
    return kernels.rollout_kernel(h.t, h.head, h.count, h.valid_from, h.fresh, h.wheels, h.cmd,
                                  h.odom, np.ascontiguousarray(pose, dtype=float),
                                  np.ascontiguousarray(t_capture, dtype=float),
                                  float(t_target), *h.model)


def rollout_numpy(
    history: CommandHistory, pose: FloatArray, t_capture: FloatArray, t_target: float
) -> FloatArray:
    """`rollout` in numpy (the reference the kernel is tested against)."""
    pose = np.asarray(pose, dtype=float)
    if history.count == 0:
        return pose.copy()
    n = history.n
    tc = np.minimum(np.asarray(t_capture, dtype=float), t_target)
    both = history.odometry_at_numpy(np.concatenate([tc, np.full(n, float(t_target))]))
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


class DelayAwarePredictor:
    """Smith-predictor state estimate with a filtered correction (vectorised).

    Keeps, per robot, the SE(2) map T from the model odometry to the field frame. Each new
    measurement (a new t_capture) moves T by a fraction `gain` of the innovation
    (measured pose minus T applied to the odometry at t_capture), rotating about the
    predicted position; gain 1 reproduces `rollout` exactly, gain < 1 averages pose noise
    over about 1/gain frames. Innovations above `snap_m` / `snap_rad` (and the first
    measurement after a reset) are taken in full. The prediction at any time is T applied
    to the odometry then.
    """

    def __init__(self, history: CommandHistory, gain: float = 1.0, snap_m: float = 0.15,
                 snap_rad: float = 0.5, gain_theta: float | None = None) -> None:
        self.h = history
        self.gain = gain
        self.gain_theta = gain if gain_theta is None else gain_theta
        self.snap_m = snap_m
        self.snap_rad = snap_rad
        n = history.n
        self.T = np.zeros((n, 3))  # (tx, ty, ttheta): field = R(ttheta) odom + t
        self.known = np.zeros(n, dtype=bool)
        self.last_tc = np.full(n, np.nan)

    def reset(self, mask: NDArray[np.bool_]) -> None:
        self.known[np.asarray(mask, dtype=bool)] = False
        self.last_tc[np.asarray(mask, dtype=bool)] = np.nan

    def _apply(self, odom: FloatArray) -> FloatArray:
        c, s = np.cos(self.T[:, 2]), np.sin(self.T[:, 2])
        out = np.empty_like(odom)
        out[:, 0] = c * odom[:, 0] - s * odom[:, 1] + self.T[:, 0]
        out[:, 1] = s * odom[:, 0] + c * odom[:, 1] + self.T[:, 1]
        out[:, 2] = wrap_angle(odom[:, 2] + self.T[:, 2])
        return out

    def predict(
        self, pose: FloatArray, t_capture: FloatArray, t_target: float, ok: NDArray[np.bool_]
    ) -> FloatArray:
        """Update with the measurements (rows `ok` with a new t_capture), predict at t_target."""
        h = self.h
        if h.count == 0 or (self.gain >= 1.0 and self.gain_theta >= 1.0):
            return rollout(h, pose, t_capture, t_target)
        return kernels.delay_aware_kernel(
            h.t, h.head, h.count, h.valid_from, h.fresh, h.wheels, h.cmd, h.odom, self.T,
            self.known, self.last_tc, np.ascontiguousarray(pose, dtype=float),
            np.ascontiguousarray(t_capture, dtype=float), float(t_target),
            np.ascontiguousarray(ok, dtype=bool),
            self.gain, self.gain_theta, self.snap_m, self.snap_rad, *h.model)

    def predict_numpy(
        self, pose: FloatArray, t_capture: FloatArray, t_target: float, ok: NDArray[np.bool_]
    ) -> FloatArray:
        """`predict` in numpy (the reference the kernel is tested against)."""
        h = self.h
        if h.count == 0 or (self.gain >= 1.0 and self.gain_theta >= 1.0):
            return rollout_numpy(h, pose, t_capture, t_target)
        n = h.n
        tc = np.minimum(np.asarray(t_capture, dtype=float), t_target)
        both = h.odometry_at_numpy(np.concatenate([tc, np.full(n, float(t_target))]))
        o_c, o_t = both[:n], both[n:]
        fresh = h.fresh | ~self.known
        new = ok & (fresh | (tc != self.last_tc))
        p_hat = self._apply(o_c)
        dx, dy = pose[:, 0] - p_hat[:, 0], pose[:, 1] - p_hat[:, 1]
        dth = wrap_angle(pose[:, 2] - p_hat[:, 2])
        big = (np.hypot(dx, dy) > self.snap_m) | (np.abs(dth) > self.snap_rad) | fresh
        g = np.where(new, np.where(big, 1.0, self.gain), 0.0)
        g_th = np.where(new, np.where(big, 1.0, self.gain_theta), 0.0)
        # rotate T by g_th*dth about p_hat, then translate by g*(dx, dy)
        a = g_th * dth
        ca, sa = np.cos(a), np.sin(a)
        rx, ry = self.T[:, 0] - p_hat[:, 0], self.T[:, 1] - p_hat[:, 1]
        self.T[:, 0] = p_hat[:, 0] + ca * rx - sa * ry + g * dx
        self.T[:, 1] = p_hat[:, 1] + sa * rx + ca * ry + g * dy
        self.T[:, 2] = self.T[:, 2] + a
        self.known |= ok
        self.last_tc = np.where(ok, tc, self.last_tc)
        out = self._apply(o_t)
        unknown = ~self.known
        out[unknown] = pose[unknown]
        return out
