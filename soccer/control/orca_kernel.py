"""`soccer.control.orca.solve_lines` compiled (numba `@njit(cache=True)`; pure).

The same enumeration of the candidate optima of the 2-D programme, in the same order
(clipped preferred velocity; its projection onto each violated line; every pairwise
line intersection; each line's two crossings of the speed circle; zero), the same
feasibility test and the same first-minimum choice, one robot at a time instead of
(N, C, K) arrays: for 22 robots with 8 neighbours the arrays were about 0.8 ms of the
tick (docs/control.md, "Speed of the loop step"). tests/control/test_kernels.py checks
it against `orca.solve_lines_numpy`. Velocities in m/s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _worst(cx, cy, nrm, c, valid, vmax):  # type: ignore[no-untyped-def]
    """Largest violation of candidate (cx, cy): a line's, or the speed circle's (NaN: inf)."""
    w = -math.inf
    for k in range(c.shape[0]):
        if valid[k]:
            s = -((nrm[k, 0] * cx + nrm[k, 1] * cy) - c[k])
            if s != s or w != w:
                w = math.nan
            elif s > w:
                w = s
    r = math.hypot(cx, cy) - vmax
    if w != w or r != r:
        return math.inf
    return w if w >= r else r


@njit(cache=True)
def solve_lines_kernel(v_pref, point, n_in, valid, vmax):  # type: ignore[no-untyped-def]
    """(v (N, 2), feasible (N,)) as `orca.solve_lines`."""
    N, K = valid.shape
    out = np.empty((N, 2))
    feas = np.empty(N, dtype=np.bool_)
    nrm = np.empty((K, 2))
    c = np.empty(K)
    n_c = 2 + K * K + 3 * K
    cand = np.empty((n_c, 2))
    for i in range(N):
        for k in range(K):
            if valid[i, k]:
                nrm[k, 0], nrm[k, 1] = n_in[i, k, 0], n_in[i, k, 1]
                px, py = point[i, k, 0], point[i, k, 1]
            else:
                nrm[k, 0], nrm[k, 1], px, py = 0.0, 0.0, 0.0, 0.0
            c[k] = nrm[k, 0] * px + nrm[k, 1] * py
        vx, vy = v_pref[i, 0], v_pref[i, 1]
        sp = math.hypot(vx, vy)
        if sp > vmax:
            f = vmax / max(sp, 1e-12)
            cand[0, 0], cand[0, 1] = vx * f, vy * f
        else:
            cand[0, 0], cand[0, 1] = vx, vy
        j = 1
        for k in range(K):
            viol = c[k] - (nrm[k, 0] * vx + nrm[k, 1] * vy)
            m = viol if (viol > 0.0 or viol != viol) else 0.0
            cand[j, 0], cand[j, 1] = vx + m * nrm[k, 0], vy + m * nrm[k, 1]
            j += 1
        for k in range(K):
            a0, a1 = nrm[k, 0], nrm[k, 1]
            for m2 in range(K):
                b0, b1 = nrm[m2, 0], nrm[m2, 1]
                det = a0 * b1 - a1 * b0
                if abs(det) > 1e-9:
                    cand[j, 0] = (c[k] * b1 - c[m2] * a1) / det
                    cand[j, 1] = (a0 * c[m2] - b0 * c[k]) / det
                else:
                    cand[j, 0], cand[j, 1] = math.nan, math.nan
                j += 1
        for s in (1.0, -1.0):
            for k in range(K):
                if c[k] * c[k] <= vmax * vmax and valid[i, k]:
                    h = math.sqrt(max(vmax * vmax - c[k] * c[k], 0.0))
                    cand[j, 0] = c[k] * nrm[k, 0] + s * h * -nrm[k, 1]
                    cand[j, 1] = c[k] * nrm[k, 1] + s * h * nrm[k, 0]
                else:
                    cand[j, 0], cand[j, 1] = math.nan, math.nan
                j += 1
        cand[j, 0], cand[j, 1] = 0.0, 0.0
        best, best_cost = 0, math.inf
        least, least_worst = 0, math.inf
        any_ok = False
        for q in range(n_c):
            w = _worst(cand[q, 0], cand[q, 1], nrm, c, valid[i], vmax)
            if w < least_worst:
                least, least_worst = q, w
            if w <= 1e-7:
                any_ok = True
                dx, dy = cand[q, 0] - vx, cand[q, 1] - vy
                cost = dx * dx + dy * dy
                if cost < best_cost:
                    best, best_cost = q, cost
        if not any_ok:
            best = least
        out[i, 0], out[i, 1] = cand[best, 0], cand[best, 1]
        feas[i] = any_ok
    return out, feas


@njit(cache=True)
def orca_lines_kernel(rel_p, rel_v, vel, radius, share, tau, dt):  # type: ignore[no-untyped-def]
    """(point, n) (N, K, 2) as `orca.orca_lines`, pair by pair (vel (N, K, 2))."""
    N, K = radius.shape
    point = np.empty((N, K, 2))
    nrm = np.empty((N, K, 2))
    inv_tau, inv_dt = 1.0 / tau, 1.0 / dt
    for i in range(N):
        for k in range(K):
            x, y = rel_p[i, k, 0], rel_p[i, k, 1]
            rvx, rvy = rel_v[i, k, 0], rel_v[i, k, 1]
            r = radius[i, k]
            dist2 = x * x + y * y
            r2 = r * r
            apart = dist2 > r2
            wx, wy = rvx - x / tau, rvy - y / tau
            w2 = wx * wx + wy * wy
            dot1 = wx * x + wy * y
            cutoff = apart and dot1 < 0 and dot1 * dot1 > r2 * w2
            if apart:
                ix, iy = wx, wy
            else:
                ix, iy = rvx - x / dt, rvy - y / dt
            wl = math.sqrt(ix * ix + iy * iy)
            if wl <= 1e-12:  # at the cut-off centre: straight away from the neighbour
                m = max(math.sqrt(dist2), 1e-12)
                ux, uy = -x / m, -y / m
            else:
                ux, uy = ix / wl, iy / wl
            if cutoff or not apart:
                g = r * (inv_tau if apart else inv_dt) - wl
                ax, ay = g * ux, g * uy
                nx, ny = ux, uy
            else:
                leg = math.sqrt(max(dist2 - r2, 0.0))
                left = (x * wy - y * wx) > 1e-9 * (math.sqrt(dist2 * w2) + 1e-12)
                if left:
                    dx, dy = x * leg - y * r, x * r + y * leg
                else:
                    dx, dy = -(x * leg + y * r), -(-x * r + y * leg)
                q = max(dist2, 1e-12)
                dx, dy = dx / q, dy / q
                s = rvx * dx + rvy * dy
                ax, ay = s * dx - rvx, s * dy - rvy
                nx, ny = -dy, dx
            point[i, k, 0] = vel[i, k, 0] + share[i, k] * ax
            point[i, k, 1] = vel[i, k, 1] + share[i, k] * ay
            nrm[i, k, 0], nrm[i, k, 1] = nx, ny
    return point, nrm
