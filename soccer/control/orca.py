"""Velocity selection for avoidance (pure geometry, vectorised over robots; m, s, m/s).

- `orca_lines`: the ORCA half-planes of van den Berg, Guy, Lin, Manocha, "Reciprocal
  n-body collision avoidance" (2011), one per (robot, neighbour) pair;
- `solve_lines`: the velocity closest to the preferred one inside all half-planes and the
  speed circle, solved exactly by enumerating the candidate optima of the 2-D programme;
- `sample_velocity`: sampled reciprocal velocity obstacles with a time-to-collision
  penalty (van den Berg, Lin, Manocha 2008), the way TIGERs' and ER-Force's planners
  score sampled candidates against predicted obstacles.

Used by `soccer.control.avoid` (docs/control.md, "Avoidance").
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from soccer.control.orca_kernel import orca_lines_kernel, solve_lines_kernel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def rot(v: FloatArray, a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def orca_lines(
    rel_p: FloatArray, rel_v: FloatArray, vel: FloatArray, radius: FloatArray, share: FloatArray,
    tau: float, dt: float,
) -> tuple[FloatArray, FloatArray]:
    """ORCA half-planes {v : n . (v - point) >= 0} for (N, K) pairs: (point, n) each (N, K, 2).

    rel_p = p_j - p_i, rel_v = v_i - v_j, vel = v_i (N, 1, 2) broadcast, radius (N, K)
    combined, share (N, K) of the avoidance i takes; tau the horizon, dt the period (s).
    Compiled (soccer/control/orca_kernel.py); `orca_lines_numpy` states the same."""
    shape = np.broadcast_shapes(np.shape(rel_p), np.shape(rel_v), np.shape(vel))
    N, K = shape[0], shape[1]
    a, b, c = (np.ascontiguousarray(np.broadcast_to(x, shape), dtype=float)
               for x in (rel_p, rel_v, vel))
    r, sh = (np.ascontiguousarray(np.broadcast_to(x, (N, K)), dtype=float)
             for x in (radius, share))
    return orca_lines_kernel(a, b, c, r, sh, float(tau), float(dt))  # type: ignore[no-any-return]


def orca_lines_numpy(
    rel_p: FloatArray, rel_v: FloatArray, vel: FloatArray, radius: FloatArray, share: FloatArray,
    tau: float, dt: float,
) -> tuple[FloatArray, FloatArray]:
    """`orca_lines` in numpy (the reference)."""
    dist2 = (rel_p**2).sum(-1)
    r2 = radius**2
    apart = dist2 > r2
    w = rel_v - rel_p / tau
    w2 = (w**2).sum(-1)
    dot1 = (w * rel_p).sum(-1)
    cutoff = apart & (dot1 < 0) & (dot1**2 > r2 * w2)
    # cut-off circle (and the colliding case, with the period instead of the horizon)
    w_in = np.where(apart[..., None], w, rel_v - rel_p / dt)
    wl = np.sqrt((w_in**2).sum(-1))
    away = -rel_p / np.maximum(np.sqrt(dist2), 1e-12)[..., None]
    tiny = wl <= 1e-12  # w at the cut-off centre: push straight away from the neighbour
    unit_w = np.where(tiny[..., None], away, w_in / np.where(tiny, 1.0, wl)[..., None])
    inv = np.where(apart, 1.0 / tau, 1.0 / dt)
    u_circle = (radius * inv - wl)[..., None] * unit_w
    # legs
    leg = np.sqrt(np.maximum(dist2 - r2, 0.0))
    x, y = rel_p[..., 0], rel_p[..., 1]
    # which leg; a (numerically) collinear w takes the right leg, so that two robots in an
    # exactly symmetric conflict make mirror choices (both keep right)
    left = (x * w[..., 1] - y * w[..., 0]) > 1e-9 * (np.sqrt(dist2 * w2) + 1e-12)
    d_left = np.stack([x * leg - y * radius, x * radius + y * leg], -1)
    d_right = -np.stack([x * leg + y * radius, -x * radius + y * leg], -1)
    d = np.where(left[..., None], d_left, d_right) / np.maximum(dist2, 1e-12)[..., None]
    u_leg = (rel_v * d).sum(-1)[..., None] * d - rel_v
    use_circle = cutoff | ~apart
    u = np.where(use_circle[..., None], u_circle, u_leg)
    n_circle = unit_w
    n_leg = np.stack([-d[..., 1], d[..., 0]], -1)  # left normal of the leg direction
    n = np.where(use_circle[..., None], n_circle, n_leg)
    point = vel + share[..., None] * u
    return point, n


def solve_lines(
    v_pref: FloatArray, point: FloatArray, n: FloatArray, valid: BoolArray, vmax: float
) -> tuple[FloatArray, BoolArray]:
    """argmin |v - v_pref| over v in every valid half-plane and |v| <= vmax, per robot.

    Returns (v (N, 2), feasible (N,)); infeasible rows get the least-violating candidate.
    Compiled (soccer/control/orca_kernel.py); `solve_lines_numpy` states the same."""
    return solve_lines_kernel(np.ascontiguousarray(v_pref, dtype=float),
                              np.ascontiguousarray(point, dtype=float),
                              np.ascontiguousarray(n, dtype=float),
                              np.ascontiguousarray(valid, dtype=bool), float(vmax))


def solve_lines_numpy(
    v_pref: FloatArray, point: FloatArray, n: FloatArray, valid: BoolArray, vmax: float
) -> tuple[FloatArray, BoolArray]:
    """`solve_lines` in numpy: the candidates as (N, C, K) arrays (the reference)."""
    N, K = valid.shape
    n = np.where(valid[..., None], n, 0.0)
    point = np.where(valid[..., None], point, 0.0)
    c = (n * point).sum(-1)  # n . v >= c
    sp = np.hypot(v_pref[:, 0], v_pref[:, 1])
    cands = [np.where((sp > vmax)[:, None], v_pref * (vmax / np.maximum(sp, 1e-12))[:, None],
                      v_pref)[:, None, :]]
    viol = c - (n * v_pref[:, None, :]).sum(-1)  # > 0: v_pref violates line k
    cands.append(v_pref[:, None, :] + np.maximum(viol, 0.0)[..., None] * n)
    # pairwise intersections n_k . v = c_k, n_l . v = c_l
    a, b = n[:, :, None, :], n[:, None, :, :]
    det = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    ck, cl = c[:, :, None], c[:, None, :]
    ok = np.abs(det) > 1e-9
    sd = np.where(ok, det, 1.0)
    vx = (ck * b[..., 1] - cl * a[..., 1]) / sd
    vy = (a[..., 0] * cl - b[..., 0] * ck) / sd
    inter = np.stack([np.where(ok, vx, np.nan), np.where(ok, vy, np.nan)], -1)
    cands.append(inter.reshape(N, K * K, 2))
    # line k with the circle |v| = vmax: foot c_k n_k plus/minus along the line
    foot = c[..., None] * n
    h = np.sqrt(np.maximum(vmax**2 - c**2, 0.0))[..., None]
    along = np.stack([-n[..., 1], n[..., 0]], -1)
    ring = (c**2 <= vmax**2) & valid
    for s in (1.0, -1.0):
        cands.append(np.where(ring[..., None], foot + s * h * along, np.nan))
    cands.append(np.zeros((N, 1, 2)))
    cand = np.concatenate(cands, axis=1)  # (N, C, 2)
    slack = (n[:, None, :, :] * cand[:, :, None, :]).sum(-1) - c[:, None, :]  # (N, C, K)
    worst = np.where(valid[:, None, :], -slack, -np.inf).max(-1)
    worst = np.maximum(worst, np.hypot(cand[..., 0], cand[..., 1]) - vmax)
    worst = np.where(np.isnan(worst), np.inf, worst)
    feasible = worst <= 1e-7
    cost = ((cand - v_pref[:, None, :]) ** 2).sum(-1)
    cost = np.where(feasible, cost, np.inf)
    best = np.argmin(cost, axis=1)
    any_ok = feasible.any(axis=1)
    best = np.where(any_ok, best, np.argmin(worst, axis=1))
    return cand[np.arange(N), best], np.asarray(any_ok, dtype=bool)


def sample_velocity(
    v_pref: FloatArray, vel_i: FloatArray, rel_p: FloatArray, vel_j: FloatArray,
    radius: FloatArray, share: FloatArray, valid: BoolArray, vmax: float, horizon: float,
) -> FloatArray:
    """The sampling planner: the best of candidate velocities by deviation + collision time.

    Cost of a candidate v: |v - v_pref| / vmax + w / (time to the first collision), the
    penalty of the sampled reciprocal velocity obstacles (van den Berg, Lin, Manocha 2008);
    against a neighbour that shares the avoidance (share 0.5) the candidate is checked as
    the reciprocal velocity 2 v - v_i. rel_p = p_j - p_i (N, K, 2), vel_i (N, 2) current
    velocity, vel_j neighbour velocities (N, K, 2), radius / share (N, K)."""
    N = v_pref.shape[0]
    base = np.arctan2(v_pref[:, 1], v_pref[:, 0])
    offs = np.radians(np.arange(-150, 151, 25))
    speeds = vmax * np.array([0.25, 0.5, 0.75, 1.0])
    ang = base[:, None, None] + offs[None, :, None]
    grid = np.stack([np.cos(ang) * speeds, np.sin(ang) * speeds], -1).reshape(N, -1, 2)
    cand = np.concatenate([v_pref[:, None, :], grid, np.zeros((N, 1, 2))], axis=1)  # (N, C, 2)
    # first time |rel_p - (v - v_j) t| = radius, per candidate and neighbour
    vi = vel_i[:, None, None, :]
    dv = (cand[:, :, None, :] - vi) / share[:, None, :, None] + vi - vel_j[:, None, :, :]
    p = rel_p[:, None, :, :]
    aa = (dv**2).sum(-1)
    bb = (p * dv).sum(-1)  # |p - dv t|^2 = |p|^2 - 2 bb t + aa t^2
    cc = (p**2).sum(-1) - radius[:, None, :] ** 2
    disc = bb**2 - aa * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_hit = np.where(disc >= 0, (bb - np.sqrt(np.maximum(disc, 0))) / np.maximum(aa, 1e-12),
                         np.inf)
    t_hit = np.where(cc <= 0, np.where(bb > 0, 0.0, np.inf), t_hit)  # overlapping: closing?
    t_hit = np.where((t_hit < 0) | ~valid[:, None, :], np.inf, t_hit)
    ttc = t_hit.min(-1)
    dev = np.hypot(*(cand - v_pref[:, None, :]).transpose(2, 0, 1)) / vmax
    left = ((v_pref[:, None, 0] * cand[..., 1] - v_pref[:, None, 1] * cand[..., 0]) > 1e-9)
    cost = dev + 0.3 / np.maximum(np.where(ttc > horizon, np.inf, ttc), 1e-3) + 0.02 * left
    return cand[np.arange(N), np.argmin(cost, axis=1)]


def pair_gaps(a: FloatArray, b: FloatArray) -> FloatArray:
    """(len(a), len(b)) centre distances; equal indices of the same array and NaN: inf."""
    d = a[:, None, :] - b[None, :, :]
    g = np.hypot(d[..., 0], d[..., 1])
    if a is b:
        np.fill_diagonal(g, np.inf)
    return np.where(np.isfinite(g), g, np.inf)
