"""`soccer.control.orca` compiled (numba `@njit(cache=True)`; pure).

`solve_lines_kernel`: the same enumeration of the candidate optima of the 2-D programme,
in the same order (clipped preferred velocity; its projection onto each violated line;
every pairwise line intersection; each line's two crossings of the speed circle; zero),
the same feasibility test and the same first-minimum choice, one robot at a time instead
of (N, C, K) arrays. Once a feasible candidate is known, a candidate that does not cost
less is not tested (it could not be chosen): the common case, a free preferred velocity,
tests one candidate instead of 2 + K^2 + 3K. `orca_lines_kernel`: the half-planes pair by
pair. `choose_kernel`: both, and the keep-right retry of `soccer.control.avoid.Avoider`,
in one call per tick. tests/control/test_kernels.py checks them against
`orca.solve_lines_numpy`, `orca.orca_lines_numpy` and `avoid_numpy.choose_numpy`.
Velocities in m/s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _worst(cx, cy, nrm, c, valid, vmax, above):  # type: ignore[no-untyped-def]
    """Largest violation of candidate (cx, cy): a line's, or the speed circle's (NaN: inf);
    inf as soon as it is known to exceed `above` (the caller has no use for it then):
    the lines first, the circle's hypot only when its square could still be under it."""
    w = -math.inf
    for k in range(c.shape[0]):
        if valid[k]:
            s = -((nrm[k, 0] * cx + nrm[k, 1] * cy) - c[k])
            if s != s:
                return math.inf
            if s > w:
                if s > above:
                    return math.inf
                w = s
    lim = (above + vmax) * (1.0 + 1e-9)  # hypot - vmax > above, whatever the rounding
    if above + vmax > 0.0 and cx * cx + cy * cy > lim * lim:
        return math.inf
    r = math.hypot(cx, cy) - vmax
    if r != r:
        return math.inf
    w = w if w >= r else r
    if w > above:
        return math.inf
    return w


@njit(cache=True)
def _solve_one(vx, vy, nrm, c, valid, vmax, blk):  # type: ignore[no-untyped-def]
    """(v_x, v_y, feasible) for one robot: nrm (K, 2) and c (K,) its lines (zero where not
    valid), `orca.solve_lines_numpy`'s candidates in its order.

    The candidates after the projections (intersections, circle crossings, zero: the
    *block*) do not depend on v_pref. blk (4,): [known, x, y, worst]; when a call finds
    no feasible candidate at all it stores the block's least violating one there
    (known = 1), and a later call for the same lines with blk known evaluates only its
    own first 1 + K candidates against it (the keep-right retry)."""
    K = c.shape[0]
    best_x, best_y, best_cost = 0.0, 0.0, math.inf
    any_ok = False
    sp = math.hypot(vx, vy)
    if sp > vmax:
        f = vmax / max(sp, 1e-12)
        cx, cy = vx * f, vy * f
    else:
        cx, cy = vx, vy
    least_x, least_y, least_worst = cx, cy, math.inf
    bx, by, bw = 0.0, 0.0, math.inf  # the block's own least violating candidate
    known = blk[0] == 1.0
    n_c = K + 1 if known else 2 + K * K + 3 * K
    for q in range(n_c):
        if q == 0:
            pass
        elif q <= K:  # the projection onto line k
            k = q - 1
            viol = c[k] - (nrm[k, 0] * vx + nrm[k, 1] * vy)
            m = viol if (viol > 0.0 or viol != viol) else 0.0
            cx, cy = vx + m * nrm[k, 0], vy + m * nrm[k, 1]
        elif q <= K + K * K:  # lines k and m2 intersecting
            k, m2 = (q - 1 - K) // K, (q - 1 - K) % K
            a0, a1 = nrm[k, 0], nrm[k, 1]
            b0, b1 = nrm[m2, 0], nrm[m2, 1]
            det = a0 * b1 - a1 * b0
            if abs(det) > 1e-9:
                cx = (c[k] * b1 - c[m2] * a1) / det
                cy = (a0 * c[m2] - b0 * c[k]) / det
            else:
                cx, cy = math.nan, math.nan
        elif q <= K + K * K + 2 * K:  # line k and the speed circle, s = +1 then -1
            r = q - 1 - K - K * K
            s, k = (1.0 if r < K else -1.0), r % K
            if c[k] * c[k] <= vmax * vmax and valid[k]:
                h = math.sqrt(max(vmax * vmax - c[k] * c[k], 0.0))
                cx = c[k] * nrm[k, 0] + s * h * -nrm[k, 1]
                cy = c[k] * nrm[k, 1] + s * h * nrm[k, 0]
            else:
                cx, cy = math.nan, math.nan
        else:
            cx, cy = 0.0, 0.0
        dx, dy = cx - vx, cy - vy
        cost = dx * dx + dy * dy
        if any_ok and not cost < best_cost:
            continue  # cannot be chosen (the first of equal costs is kept)
        # only whether it is feasible, or (none is yet) the least violating, matters; in
        # the block, also the block's own least violating one
        above = 1e-7 if any_ok else max(bw if q > K else least_worst, 1e-7)
        w = _worst(cx, cy, nrm, c, valid, vmax, above)
        if w < least_worst:
            least_x, least_y, least_worst = cx, cy, w
        if q > K and w < bw:
            bx, by, bw = cx, cy, w
        if w <= 1e-7:
            any_ok = True
            if cost < best_cost:
                best_x, best_y, best_cost = cx, cy, cost
    if any_ok:
        return best_x, best_y, True
    if known:  # no candidate of the block is feasible: its least against this call's
        if blk[3] < least_worst:
            return blk[1], blk[2], False
    else:
        blk[0], blk[1], blk[2], blk[3] = 1.0, bx, by, bw
    return least_x, least_y, False


@njit(cache=True)
def _lines_of(i, point, n_in, valid, nrm, c):  # type: ignore[no-untyped-def]
    """Robot i's lines into nrm (K, 2), c (K,): n . v >= c, zero where not valid."""
    for k in range(c.shape[0]):
        if valid[i, k]:
            nrm[k, 0], nrm[k, 1] = n_in[i, k, 0], n_in[i, k, 1]
            px, py = point[i, k, 0], point[i, k, 1]
        else:
            nrm[k, 0], nrm[k, 1], px, py = 0.0, 0.0, 0.0, 0.0
        c[k] = nrm[k, 0] * px + nrm[k, 1] * py


@njit(cache=True)
def solve_lines_kernel(v_pref, point, n_in, valid, vmax):  # type: ignore[no-untyped-def]
    """(v (N, 2), feasible (N,)) as `orca.solve_lines`."""
    N, K = valid.shape
    out = np.empty((N, 2))
    feas = np.empty(N, dtype=np.bool_)
    nrm = np.empty((K, 2))
    c = np.empty(K)
    blk = np.zeros(4)
    for i in range(N):
        _lines_of(i, point, n_in, valid, nrm, c)
        blk[0] = 0.0
        out[i, 0], out[i, 1], feas[i] = _solve_one(v_pref[i, 0], v_pref[i, 1], nrm, c,
                                                   valid[i], vmax, blk)
    return out, feas


@njit(cache=True)
def _orca_line(x, y, rvx, rvy, r, tau, dt, inv_tau, inv_dt):  # type: ignore[no-untyped-def]
    """One pair's ORCA half-plane: (u_x, u_y, n_x, n_y), u the change of relative
    velocity to its boundary (`orca.orca_lines_numpy`)."""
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
        return g * ux, g * uy, ux, uy
    leg = math.sqrt(max(dist2 - r2, 0.0))
    left = (x * wy - y * wx) > 1e-9 * (math.sqrt(dist2 * w2) + 1e-12)
    if left:
        dx, dy = x * leg - y * r, x * r + y * leg
    else:
        dx, dy = -(x * leg + y * r), -(-x * r + y * leg)
    q = max(dist2, 1e-12)
    dx, dy = dx / q, dy / q
    s = rvx * dx + rvy * dy
    return s * dx - rvx, s * dy - rvy, -dy, dx


@njit(cache=True)
def orca_lines_kernel(rel_p, rel_v, vel, radius, share, tau, dt):  # type: ignore[no-untyped-def]
    """(point, n) (N, K, 2) as `orca.orca_lines`, pair by pair (vel (N, K, 2))."""
    N, K = radius.shape
    point = np.empty((N, K, 2))
    nrm = np.empty((N, K, 2))
    inv_tau, inv_dt = 1.0 / tau, 1.0 / dt
    for i in range(N):
        for k in range(K):
            ax, ay, nx, ny = _orca_line(rel_p[i, k, 0], rel_p[i, k, 1], rel_v[i, k, 0],
                                        rel_v[i, k, 1], radius[i, k], tau, dt, inv_tau, inv_dt)
            point[i, k, 0] = vel[i, k, 0] + share[i, k] * ax
            point[i, k, 1] = vel[i, k, 1] + share[i, k] * ay
            nrm[i, k, 0], nrm[i, k, 1] = nx, ny
    return point, nrm


@njit(cache=True)
def choose_kernel(v_pref, vel_i, rel, vj, radius, share, valid, tau, dt, vmax, cos_b, sin_b):  # type: ignore[no-untyped-def]
    """The ORCA velocity (N, 2) of `Avoider._choose`: each robot's half-planes against its
    valid neighbours (rel = p_j - p_i, vj (N, K, 2), radius / share (N, K)), the velocity
    closest to v_pref in them and |v| <= vmax, and, when that is not v_pref, the same for
    v_pref rotated by the keep-right bias (cos_b, sin_b of -bias_rad)."""
    N, K = valid.shape
    out = np.empty((N, 2))
    nrm = np.empty((K, 2))
    c = np.empty(K)
    blk = np.zeros(4)
    inv_tau, inv_dt = 1.0 / tau, 1.0 / dt
    for i in range(N):
        vx, vy = vel_i[i, 0], vel_i[i, 1]
        for k in range(K):
            if valid[i, k]:
                ax, ay, nx, ny = _orca_line(rel[i, k, 0], rel[i, k, 1], vx - vj[i, k, 0],
                                            vy - vj[i, k, 1], radius[i, k], tau, dt,
                                            inv_tau, inv_dt)
                px, py = vx + share[i, k] * ax, vy + share[i, k] * ay
                nrm[k, 0], nrm[k, 1] = nx, ny
                c[k] = nx * px + ny * py
            else:
                nrm[k, 0], nrm[k, 1], c[k] = 0.0, 0.0, 0.0
        px, py = v_pref[i, 0], v_pref[i, 1]
        blk[0] = 0.0
        ox, oy, _ = _solve_one(px, py, nrm, c, valid[i], vmax, blk)
        if math.hypot(ox - px, oy - py) > 1e-9:  # everybody keeps right
            ox, oy, _ = _solve_one(cos_b * px - sin_b * py, sin_b * px + cos_b * py, nrm, c,
                                   valid[i], vmax, blk)
        out[i, 0], out[i, 1] = ox, oy
    return out
