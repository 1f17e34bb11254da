"""The reference's Bezier path sampled in one compiled loop (numba `@njit(cache=True)`; pure).

`sample_path` is the driving branch of `soccer.control.reference.Trajectory.sample_array`
(a cubic Bezier, its speed profile over the arc length, the heading and the curvature
speed), written per sample instead of as some forty whole-array numpy operations with
their temporaries. The same formulas in the same order; `sample_numpy` there is the numpy
statement it is tested against (tests/control/test_reference.py). It is what tabulates a
plan for `soccer.control.refbank.RefBank` (a 50 s path is 12 000 samples), the one long
part of a replan (docs/control.md, "A burst of goals read as a stalled host").
Times in s, arc length in m, poses (x m, y m, theta rad), (v m/s, omega rad/s).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def sample_path(tau, node_t, node_s, node_v, node_u, ctrl, goal):  # type: ignore[no-untyped-def]
    """Poses (K, 3) and (v, omega) (K, 2) at the times `tau` (K,) since the path's start
    (s); nodes: time, arc length, speed and Bezier parameter (M,); ctrl (4, 2) the Bezier's
    control points; goal (3,) the pose from the path's end on."""
    k, m = tau.shape[0], node_t.shape[0]
    pose = np.empty((k, 3))
    vel = np.empty((k, 2))
    t_last = node_t[m - 1]
    for j in range(k):
        tj = tau[j]
        if tj != tj:  # NaN time: NaN row (as numpy's arithmetic gives)
            pose[j, 0], pose[j, 1], pose[j, 2] = np.nan, np.nan, np.nan
            vel[j, 0], vel[j, 1] = np.nan, np.nan
            continue
        if tj >= t_last - 1e-9:  # at the goal (numpy: the `done` rows)
            pose[j, 0], pose[j, 1], pose[j, 2] = goal[0], goal[1], goal[2]
            vel[j, 0], vel[j, 1] = 0.0, 0.0
            continue
        c = min(max(tj, 0.0), t_last)
        # the node interval (searchsorted right, minus one, clipped)
        i = min(max(np.searchsorted(node_t, c, side="right") - 1, 0), m - 2)
        h = c - node_t[i]
        ds = node_s[i + 1] - node_s[i]
        v0, v1 = node_v[i], node_v[i + 1]
        acc = (v1 * v1 - v0 * v0) / (2.0 * ds) if ds > 0 else 0.0
        sp = max(v0 + acc * h, 0.0)
        s = min(node_s[i] + v0 * h + 0.5 * acc * h * h, node_s[i + 1])
        u = _interp(s, i, node_s, node_u)
        a = 1.0 - u
        a3, u3 = math.pow(a, 3.0), math.pow(u, 3.0)  # numpy's a**3: pow, not a*a*a
        for d in range(2):
            p0, p1, p2, p3 = ctrl[0, d], ctrl[1, d], ctrl[2, d], ctrl[3, d]
            pose[j, d] = a3 * p0 + 3 * a * a * u * p1 + 3 * a * u * u * p2 + u3 * p3
        d1x = 3 * a * a * (ctrl[1, 0] - ctrl[0, 0]) + 6 * a * u * (ctrl[2, 0] - ctrl[1, 0]) \
            + 3 * u * u * (ctrl[3, 0] - ctrl[2, 0])
        d1y = 3 * a * a * (ctrl[1, 1] - ctrl[0, 1]) + 6 * a * u * (ctrl[2, 1] - ctrl[1, 1]) \
            + 3 * u * u * (ctrl[3, 1] - ctrl[2, 1])
        d2x = 6 * a * (ctrl[2, 0] - 2 * ctrl[1, 0] + ctrl[0, 0]) \
            + 6 * u * (ctrl[3, 0] - 2 * ctrl[2, 0] + ctrl[1, 0])
        d2y = 6 * a * (ctrl[2, 1] - 2 * ctrl[1, 1] + ctrl[0, 1]) \
            + 6 * u * (ctrl[3, 1] - 2 * ctrl[2, 1] + ctrl[1, 1])
        pose[j, 2] = math.atan2(d1y, d1x)
        n = math.hypot(d1x, d1y)
        vel[j, 0] = sp
        vel[j, 1] = sp * ((d1x * d2y - d1y * d2x) / math.pow(max(n, 1e-9), 3.0))
    return pose, vel


@njit(cache=True)
def _interp(x, guess, xp, fp):  # type: ignore[no-untyped-def]
    """numpy's `interp(x, xp, fp)` for one x, searched from the index `guess` (x is near
    it: the arc length of the time interval `guess`); numpy's arithmetic and its cases."""
    m = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[m - 1]:
        return fp[m - 1]
    j = min(max(guess, 0), m - 1)  # the last j with xp[j] <= x
    while j + 1 < m and xp[j + 1] <= x:
        j += 1
    while j > 0 and xp[j] > x:
        j -= 1
    if j == m - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if r != r:
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if r != r and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


@njit(cache=True)
def unwrap(p):  # type: ignore[no-untyped-def]
    """numpy's `unwrap(p)` of a 1-D array of angles (rad), period 2 pi: each step of more
    than pi in size corrected by whole turns; the same arithmetic (numpy's float mod is
    Python's %, its cumsum a running sum), for `RefBank.set`'s headings."""
    n = p.shape[0]
    up = p.copy()
    acc = 0.0
    for i in range(1, n):
        dd = p[i] - p[i - 1]
        ddmod = (dd - (-math.pi)) % (2.0 * math.pi) + (-math.pi)
        if ddmod == -math.pi and dd > 0:
            ddmod = math.pi
        ph = 0.0 if abs(dd) < math.pi else ddmod - dd
        acc = ph if i == 1 else acc + ph
        up[i] = p[i] + acc
    return up
