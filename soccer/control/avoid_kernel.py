"""Parts of `soccer.control.avoid.Avoider` compiled (numba `@njit(cache=True)`; pure).

The carrots' unicycle step (`Avoider._unicycle`), the goal-occupancy test
(`Avoider._occupied`) and the carrot history lookup (`Avoider.history_at`), one robot at
a time in the order of the numpy expressions they replace (kept as `*_numpy` in avoid.py;
tests/control/test_kernels.py checks them equal). m, s, m/s, rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from soccer.control.kernels import _max, _min, wrap


@njit(cache=True)
def unicycle_kernel(v, nom_next, constrained, hold, xy, heading, speed, T, turn_lim,  # type: ignore[no-untyped-def]
                    accel_lim, catchup, x_lo, x_hi, y_lo, y_hi):
    """(xy (N, 2), heading, speed, heading change) one period on (`Avoider._unicycle`);
    turn_lim = max_turn * T, accel_lim = max_accel * T; the field box [x_lo, x_hi] x
    [y_lo, y_hi] already shrunk by the robot radius."""
    n = v.shape[0]
    xy_out = np.empty((n, 2))
    h_out = np.empty(n)
    s_out = np.empty(n)
    dh_out = np.empty(n)
    for i in range(n):
        spd = math.hypot(v[i, 0], v[i, 1])
        if spd > 0.02:
            h_want = math.atan2(v[i, 1], v[i, 0])
        elif constrained[i] or hold[i]:
            h_want = heading[i]
        else:
            h_want = nom_next[i, 2]
        dh = _min(_max(wrap(h_want - heading[i]), -turn_lim), turn_lim)
        h_new = wrap(heading[i] + dh)
        s_tgt = spd * _max(0.0, math.cos(wrap(h_want - h_new)))
        s_new = _min(_max(s_tgt, speed[i] - accel_lim), speed[i] + accel_lim)
        s_new = _min(_max(s_new, 0.0), catchup)
        h_mid = heading[i] + 0.5 * dh
        ds = 0.5 * (speed[i] + s_new) * T
        xy_out[i, 0] = _min(_max(xy[i, 0] + ds * math.cos(h_mid), x_lo), x_hi)
        xy_out[i, 1] = _min(_max(xy[i, 1] + ds * math.sin(h_mid), y_lo), y_hi)
        h_out[i], s_out[i], dh_out[i] = h_new, s_new, dh
    return xy_out, h_out, s_out, dh_out


@njit(cache=True)
def occupied_kernel(goal, done, xy, others_xy, reach, world):  # type: ignore[no-untyped-def]
    """(blocked (N,), where to stop (N, 2)) as `Avoider._occupied`; reach (N + M,)."""
    n = xy.shape[0]
    m = n + others_xy.shape[0]
    blocked = np.zeros(n, dtype=np.bool_)
    target = np.empty((n, 2))
    for i in range(n):
        best, jb = math.inf, 0
        for j in range(m):
            if j < n:
                px, py = xy[j, 0], xy[j, 1]
            else:
                px, py = others_xy[j - n, 0], others_xy[j - n, 1]
            d = math.hypot(goal[i, 0] - px, goal[i, 1] - py)
            if j == i or (j < n and world[i] != world[j]) or not math.isfinite(d):
                d = math.inf
            if d < best:
                best, jb = d, j
        px, py = (xy[jb, 0], xy[jb, 1]) if jb < n else (others_xy[jb - n, 0],
                                                       others_xy[jb - n, 1])
        blocked[i] = done[i] and best < reach[jb]
        if blocked[i]:
            ax, ay = xy[i, 0] - px, xy[i, 1] - py
            al = math.hypot(ax, ay)
            q = al if al > 1e-9 else 1.0
            g = reach[jb] + 0.01
            target[i, 0], target[i, 1] = px + ax / q * g, py + ay / q * g
        else:
            target[i, 0], target[i, 1] = goal[i, 0], goal[i, 1]
    return blocked, target


@njit(cache=True)
def history_kernel(ht_ring, hxy_ring, t):  # type: ignore[no-untyped-def]
    """Carrot positions (N, 2) at times t (N,) (`Avoider.history_at`; NaN: unknown)."""
    order = np.argsort(ht_ring)
    ht = ht_ring[order]
    H = ht.shape[0]
    n = t.shape[0]
    out = np.full((n, 2), np.nan)
    lo = math.inf
    for j in range(H):
        if math.isfinite(ht[j]) and ht[j] < lo:
            lo = ht[j]
    for i in range(n):
        if not (math.isfinite(t[i]) and t[i] >= lo):
            continue
        a, b = 0, H  # searchsorted(ht, t, side="right") - 1, clipped to [0, H - 2]
        while a < b:
            mid = (a + b) // 2
            if ht[mid] <= t[i]:
                a = mid + 1
            else:
                b = mid
        k = min(max(a - 1, 0), H - 2)
        t0, t1 = ht[k], ht[k + 1]
        f = 0.0
        if math.isfinite(t0) and math.isfinite(t1) and t1 > t0:
            f = (t[i] - t0) / (t1 - t0)
        f = _min(_max(f, 0.0), 1.0)
        r0, r1 = order[k], order[k + 1]
        for c in range(2):
            x0 = hxy_ring[r0, i, c]
            out[i, c] = x0 + f * (hxy_ring[r1, i, c] - x0)
    return out
