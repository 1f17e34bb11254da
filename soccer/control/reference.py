"""Reference trajectory Y_r(t): start pose -> goal pose, smooth, within speed/accel limits.

The path is a cubic Bezier curve whose end tangents are the start and goal headings, so
the reference leaves the start pose and reaches the goal pose facing the right way. It is
time-parametrised by a speed profile along the arc length that starts and ends at rest and
respects: the speed limit, the tangential acceleration limit, a lateral (centripetal)
acceleration limit, and the wheel speed limit (|v| + L/2 |omega| <= wheel rim speed).
If start and goal positions (almost) coincide the reference is a turn on the spot. If the
goal lies behind the robot, the curve turns round (the reference never drives backwards).
At and after `t_end` the reference rests at the goal. Pure: times are passed in (s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.control.kernels import speed_passes
from soccer.control.path_kernel import sample_path
from soccer.kernel.kinematics import WHEEL_BASE_M, wrap_angle

FloatArray = NDArray[np.float64]

DEFAULT_MAX_SPEED = 0.8  # m/s
DEFAULT_MAX_ACCEL = 1.0  # m/s^2 tangential
DEFAULT_MAX_LAT_ACCEL = 1.5  # m/s^2 centripetal
DEFAULT_MAX_OMEGA = 4.0  # rad/s
DEFAULT_MAX_ALPHA = 8.0  # rad/s^2 (turn on the spot)
_NODES = 1000


@dataclass(frozen=True)
class PlannerLimits:
    """The limits `plan_reference` keeps (SI units). Build them from the robot model with
    `soccer.control.params.loop_params` (wheel rim speed and wheel base are the robot's)."""

    max_speed: float = DEFAULT_MAX_SPEED  # m/s
    max_accel: float = DEFAULT_MAX_ACCEL  # m/s^2 tangential
    max_lat_accel: float = DEFAULT_MAX_LAT_ACCEL  # m/s^2 centripetal
    max_omega: float = DEFAULT_MAX_OMEGA  # rad/s
    max_alpha: float = DEFAULT_MAX_ALPHA  # rad/s^2
    wheel_rim_speed: float = 2.0  # m/s, the robot's wheel limit times its wheel radius
    wheel_base: float = WHEEL_BASE_M  # m
    speed_cap: float = float("inf")
    """m/s: no plan is faster, not even with a goal's own max_speed (long camera delays,
    soccer.control.params.delay_speed_cap)."""

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_accel", "max_lat_accel", "max_omega", "max_alpha",
                     "wheel_rim_speed", "wheel_base", "speed_cap"):
            v = getattr(self, name)
            if not (v > 0.0 and (np.isfinite(v) or name == "speed_cap")):
                raise ValueError(f"{name} must be finite and > 0, got {v}")

    def plan(
        self, start: ArrayLike, goal: ArrayLike, t0: float, max_speed: float | None = None,
        turn_first: bool = False, v_start: float = 0.0,
    ) -> Trajectory:
        """`plan_reference` within these limits; `max_speed` (m/s, e.g. a goal's) replaces the
        speed limit for this plan only; `v_start` (m/s) the robot's speed at t0."""
        vmax = min(self.max_speed if max_speed is None else max_speed, self.speed_cap)
        return plan_reference(
            start, goal, t0, vmax, self.max_accel, max_lat_accel=self.max_lat_accel,
            max_omega=self.max_omega, max_alpha=self.max_alpha,
            wheel_rim_speed=self.wheel_rim_speed, wheel_base=self.wheel_base,
            turn_first=turn_first, v_start=v_start,
        )


@dataclass(frozen=True)
class ReferencePoint:
    pose: FloatArray  # (3,) x, y (m), theta (rad)
    v: float  # m/s
    omega: float  # rad/s


@dataclass(frozen=True)
class Trajectory:
    """Time-parametrised reference. Use `sample(t)` or the vectorised `sample_array(ts)`."""

    t0: float
    start: FloatArray
    goal: FloatArray
    ctrl: FloatArray  # (4, 2) Bezier control points; unused for a turn on the spot
    node_t: FloatArray  # (M,) times relative to t0 of the profile nodes
    node_s: FloatArray  # (M,) arc length (m) or turned angle (rad) at the nodes
    node_v: FloatArray  # (M,) speed (m/s or rad/s) at the nodes
    node_u: FloatArray  # (M,) Bezier parameter at the nodes
    spin: bool  # True: turn on the spot (node_s is the angle turned)
    then: Trajectory | None = None  # a following segment (after a turn on the spot)

    @property
    def t_end(self) -> float:
        if self.then is not None:
            return self.then.t_end
        return float(self.t0 + self.node_t[-1])

    def sample(self, t: float) -> ReferencePoint:
        pose, vel = self.sample_array(np.array([t], dtype=float))
        return ReferencePoint(pose=pose[0], v=float(vel[0, 0]), omega=float(vel[0, 1]))

    def sample_array(self, ts: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Poses (K, 3) and (v, omega) (K, 2) at the times ts (K,) (absolute seconds); the
        driving segments compiled (`path_kernel.sample_path`, the same as `sample_numpy`)."""
        return self._sample(ts, compiled=True)

    def sample_numpy(self, ts: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """`sample_array` in numpy (its statement)."""
        return self._sample(ts, compiled=False)

    def _sample(self, ts: ArrayLike, compiled: bool) -> tuple[FloatArray, FloatArray]:
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        if self.then is not None:
            late = ts >= self.then.t0
            first = replace(self, then=None)
            if not compiled:  # every segment at every time, then the one that applies
                p1, v1 = first._sample(ts, False)
                p2, v2 = self.then._sample(ts, False)
                return np.where(late[:, None], p2, p1), np.where(late[:, None], v2, v1)
            pose, vel = np.empty((ts.size, 3)), np.empty((ts.size, 2))  # each on its own
            pose[~late], vel[~late] = first._sample(ts[~late], True)
            pose[late], vel[late] = self.then._sample(ts[late], True)
            return pose, vel
        if compiled and not self.spin:
            return sample_path(np.ascontiguousarray(ts - self.t0), self.node_t, self.node_s,
                               self.node_v, self.node_u, self.ctrl, self.goal)
        ts = ts - self.t0
        tau = np.clip(ts, 0.0, self.node_t[-1])
        i = np.clip(np.searchsorted(self.node_t, tau, side="right") - 1, 0, len(self.node_t) - 2)
        h = tau - self.node_t[i]
        ds = self.node_s[i + 1] - self.node_s[i]
        v0, v1 = self.node_v[i], self.node_v[i + 1]
        acc = np.where(ds > 0, (v1 * v1 - v0 * v0) / np.where(ds > 0, 2.0 * ds, 1.0), 0.0)
        sp = np.maximum(v0 + acc * h, 0.0)
        s = np.minimum(self.node_s[i] + v0 * h + 0.5 * acc * h * h, self.node_s[i + 1])
        done = ts >= self.node_t[-1] - 1e-9
        sp = np.where(done, 0.0, sp)
        s = np.where(done, self.node_s[-1], s)
        pose = np.empty((ts.size, 3))
        vel = np.empty((ts.size, 2))
        if self.spin:
            direction = np.sign(wrap_angle(self.goal[2] - self.start[2])) or 1.0
            # no turn: at the start until t_end (the `done` rows below are at the goal)
            frac = s / self.node_s[-1] if self.node_s[-1] > 0 else np.zeros_like(s)
            pose[:, :2] = self.start[:2] + frac[:, None] * (self.goal[:2] - self.start[:2])
            pose[:, 2] = wrap_angle(self.start[2] + direction * s)
            vel[:, 0] = 0.0
            vel[:, 1] = direction * sp
        else:
            u = np.interp(s, self.node_s, self.node_u)
            p, d1, d2 = _bezier(self.ctrl, u)
            pose[:, :2] = p
            pose[:, 2] = np.arctan2(d1[:, 1], d1[:, 0])
            vel[:, 0] = sp
            vel[:, 1] = sp * _curvature(d1, d2)
        pose[done] = self.goal
        vel[done] = 0.0
        return pose, vel


def _bezier(ctrl: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    u = u[:, None]
    a = 1.0 - u
    p0, p1, p2, p3 = ctrl
    pos = a**3 * p0 + 3 * a * a * u * p1 + 3 * a * u * u * p2 + u**3 * p3
    d1 = 3 * a * a * (p1 - p0) + 6 * a * u * (p2 - p1) + 3 * u * u * (p3 - p2)
    d2 = 6 * a * (p2 - 2 * p1 + p0) + 6 * u * (p3 - 2 * p2 + p1)
    return pos, d1, d2


def _curvature(d1: FloatArray, d2: FloatArray) -> FloatArray:
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    n = np.hypot(d1[:, 0], d1[:, 1])
    return cross / np.maximum(n, 1e-9) ** 3


def _profile(
    s: FloatArray, vmax: FloatArray, accel: float, v_start: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Forward/backward pass: speeds at nodes (v_start, within the limits and what can still
    stop by the end, at the first; rest at the last) and node times."""
    v = vmax.copy()
    v[0] = min(max(v_start, 0.0), v[0])
    v[-1] = 0.0
    ds = np.diff(s)
    speed_passes(v, ds, float(accel))  # (compiled: soccer/control/kernels.py)
    vs = v[:-1] + v[1:]
    dt = np.where(vs > 0, 2.0 * ds / np.where(vs > 0, vs, 1.0), 0.0)
    return v, np.concatenate([[0.0], np.cumsum(dt)])


def plan_reference(
    start: ArrayLike,
    goal: ArrayLike,
    t0: float,
    max_speed: float = DEFAULT_MAX_SPEED,
    max_accel: float = DEFAULT_MAX_ACCEL,
    *,
    max_lat_accel: float = DEFAULT_MAX_LAT_ACCEL,
    max_omega: float = DEFAULT_MAX_OMEGA,
    max_alpha: float = DEFAULT_MAX_ALPHA,
    wheel_rim_speed: float = 2.0,
    wheel_base: float = WHEEL_BASE_M,
    turn_first: bool = False,
    v_start: float = 0.0,
    _split: bool = True,
) -> Trajectory:
    """Plan the reference from `start` to `goal` ((3,) poses) starting at time t0 (s).

    turn_first: turn on the spot towards the goal, drive straight, turn to the goal heading
    (what is done anyway when the goal is behind), e.g. to close a small sideways offset.
    v_start (m/s): the robot's forward speed at t0 (a replan of a moving robot); the
    reference then starts at that speed instead of at rest (within its limits and what can
    still stop at the goal). A plan that turns on the spot first starts at rest."""
    start = np.asarray(start, dtype=float).reshape(3)
    goal = np.asarray(goal, dtype=float).reshape(3)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        raise ValueError("start and goal poses must be finite")
    if max_speed <= 0 or max_accel <= 0:
        raise ValueError("max_speed and max_accel must be positive")
    if not np.isfinite(v_start):
        raise ValueError("v_start must be finite")
    goal = np.array([goal[0], goal[1], float(wrap_angle(goal[2]))])
    start = np.array([start[0], start[1], float(wrap_angle(start[2]))])
    dist = float(np.hypot(*(goal[:2] - start[:2])))
    w_lim = min(max_omega, 2.0 * wheel_rim_speed / wheel_base)
    if dist < 1e-3:
        turn = abs(float(wrap_angle(goal[2] - start[2])))
        s = np.linspace(0.0, turn, 50)
        v, t = _profile(s, np.full(50, w_lim), max_alpha)
        return Trajectory(t0, start, goal, np.zeros((4, 2)), t, s, v, np.zeros(50), True)
    h0 = np.array([np.cos(start[2]), np.sin(start[2])])
    h1 = np.array([np.cos(goal[2]), np.sin(goal[2])])
    k = 0.45 * dist
    ctrl = np.array([start[:2], start[:2] + k * h0, goal[:2] - k * h1, goal[:2]])
    u = np.linspace(0.0, 1.0, _NODES)
    p, d1, d2 = _bezier(ctrl, u)
    bearing = float(np.arctan2(goal[1] - start[1], goal[0] - start[0]))
    if _split and (
        turn_first
        or np.hypot(d1[:, 0], d1[:, 1]).min() < 0.5 * dist
        or abs(wrap_angle(bearing - start[2])) > 2.0
        or abs(wrap_angle(goal[2] - bearing)) > 2.0
    ):
        # goal (nearly) behind, or to be reached facing back: a cubic would have a cusp.
        # Turn on the spot towards the goal, drive there, turn to the goal heading.
        kw = dict(max_lat_accel=max_lat_accel, max_omega=max_omega, max_alpha=max_alpha,
                  wheel_rim_speed=wheel_rim_speed, wheel_base=wheel_base, _split=False)
        a = np.array([start[0], start[1], bearing])
        b = np.array([goal[0], goal[1], bearing])
        segs = [plan_reference(start, a, t0, max_speed, max_accel, **kw)]  # type: ignore[arg-type]
        segs.append(plan_reference(a, b, segs[-1].t_end, max_speed, max_accel, **kw))  # type: ignore[arg-type]
        segs.append(plan_reference(b, goal, segs[-1].t_end, max_speed, max_accel, **kw))  # type: ignore[arg-type]
        out = segs[2]
        for seg in (segs[1], segs[0]):
            out = replace(seg, then=out)
        return out
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    kappa = np.abs(_curvature(d1, d2))
    vmax = np.full(_NODES, float(max_speed))
    with np.errstate(divide="ignore"):
        vmax = np.minimum(vmax, np.sqrt(max_lat_accel / np.maximum(kappa, 1e-12)))
        vmax = np.minimum(vmax, max_omega / np.maximum(kappa, 1e-12))
    vmax = np.minimum(vmax, wheel_rim_speed / (1.0 + 0.5 * wheel_base * kappa))
    v, t = _profile(s, vmax, max_accel, v_start)
    return Trajectory(t0, start, goal, ctrl, t, s, v, u, False)


def sample_many(
    trajs: Sequence[Trajectory | None], t: float
) -> tuple[FloatArray, FloatArray]:
    """Reference poses (N, 3) and (v, omega) (N, 2) at time t; None -> NaN rows."""
    poses = np.full((len(trajs), 3), np.nan)
    vel = np.full((len(trajs), 2), np.nan)
    for i, tr in enumerate(trajs):
        if tr is not None:
            p, v = tr.sample_array(np.array([t]))
            poses[i], vel[i] = p[0], v[0]
    return poses, vel
