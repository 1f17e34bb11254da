"""Differential-drive kinematics of the paper, eqs. (1)-(6) and (9). Pure and vectorised.

Conventions (SI): wheel angular velocities in rad/s, `v` in m/s (forward speed of the
robot centroid), `omega` in rad/s (counter-clockwise), poses `(x, y, theta)` in metres and
radians with theta wrapped to (-pi, pi]. Arrays may be scalars, shape (N,) or, for poses,
shape (N, 3) (any leading shape works; the last axis of a pose is x, y, theta).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

WHEEL_RADIUS_M = 0.02
"""The wheel geometry of the simulated robot (docs/architecture.md §6): the defaults of
`soccer.kernel.robot.RobotParams` and of eq. (5)/(3) here."""
WHEEL_BASE_M = 0.065

FloatArray = NDArray[np.float64]


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Wrap angles (rad) to the half-open interval (-pi, pi]; an angle already in it comes
    back bit for bit (fmod is exact, and so are the one-turn corrections: Sterbenz)."""
    w = np.fmod(np.asarray(a, dtype=float), 2.0 * np.pi)
    w -= (2.0 * np.pi) * (w > np.pi)
    w += (2.0 * np.pi) * (w <= -np.pi)
    return w


def interpolate_poses(p0: ArrayLike, p1: ArrayLike, a: ArrayLike) -> FloatArray:
    """Poses (..., 3) a fraction `a` (broadcast against p0[..., 0]) of the way from p0 to
    p1: x, y linearly, theta along the shorter arc, wrapped to (-pi, pi]."""
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    a = np.asarray(a, dtype=float)
    out = p0 + a[..., None] * (p1 - p0)
    out[..., 2] = wrap_angle(p0[..., 2] + a * wrap_angle(p1[..., 2] - p0[..., 2]))
    return out


def body_to_wheels(
    v: ArrayLike, omega: ArrayLike, r: float = WHEEL_RADIUS_M, L: float = WHEEL_BASE_M
) -> tuple[FloatArray, FloatArray]:
    """Eq. (5): body velocity (v m/s, omega rad/s) -> (omega_left, omega_right) wheel rad/s."""
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    omega_right = v / r + (L / (2.0 * r)) * omega
    omega_left = v / r - (L / (2.0 * r)) * omega
    return omega_left, omega_right


def wheels_to_body(
    omega_left: ArrayLike, omega_right: ArrayLike, r: float = WHEEL_RADIUS_M,
    L: float = WHEEL_BASE_M,
) -> tuple[FloatArray, FloatArray]:
    """Eq. (3): wheel angular velocities (rad/s) -> (v m/s, omega rad/s)."""
    wl = np.asarray(omega_left, dtype=float)
    wr = np.asarray(omega_right, dtype=float)
    return 0.5 * r * (wr + wl), (r / L) * (wr - wl)


def arc_displacement(
    theta: ArrayLike, v: ArrayLike, omega: ArrayLike, dt: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """World-frame displacement (dx, dy, dtheta) of eq. (9) for constant (v, omega) over dt.

    Written as v*dt*cos(theta + omega*dt/2)*sinc(omega*dt/2), which equals
    (v/omega)(sin(theta+omega*dt) - sin(theta)) and is exact and smooth at omega -> 0.
    """
    theta = np.asarray(theta, dtype=float)
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    dt = np.asarray(dt, dtype=float)
    half = 0.5 * omega * dt
    chord = v * dt * np.sinc(half / np.pi)  # np.sinc(x) = sin(pi x)/(pi x)
    mid = theta + half
    return chord * np.cos(mid), chord * np.sin(mid), omega * dt


def unicycle_step(pose: ArrayLike, v: ArrayLike, omega: ArrayLike, dt: ArrayLike) -> FloatArray:
    """Eq. (9): exact pose after moving with constant (v, omega) for dt seconds.

    pose: (..., 3) array (x, y, theta); v, omega, dt broadcast against pose[..., 0].
    Returns a new (..., 3) array with theta wrapped to (-pi, pi].
    """
    pose = np.asarray(pose, dtype=float)
    dx, dy, dth = arc_displacement(pose[..., 2], v, omega, dt)
    out = np.empty(np.broadcast_shapes(pose.shape, np.shape(dx) + (3,)), dtype=float)
    out[..., 0] = pose[..., 0] + dx
    out[..., 1] = pose[..., 1] + dy
    out[..., 2] = wrap_angle(pose[..., 2] + dth)
    return out


def pose_error(ref: ArrayLike, pose: ArrayLike) -> FloatArray:
    """Paper's error E = ref - pose with E_d (eq. in III-B): columns (E_x, E_y, E_theta, E_d).

    E_d = E_x cos(theta) + E_y sin(theta), theta being the heading of `pose`.
    """
    ref = np.asarray(ref, dtype=float)
    pose = np.asarray(pose, dtype=float)
    ex = ref[..., 0] - pose[..., 0]
    ey = ref[..., 1] - pose[..., 1]
    eth = wrap_angle(ref[..., 2] - pose[..., 2])
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    return np.stack([ex, ey, eth, ex * c + ey * s], axis=-1)
