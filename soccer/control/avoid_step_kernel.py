"""`soccer.control.avoid.Avoider.step` compiled (numba `@njit(cache=True)`; pure).

The step's numpy statements (kept in soccer/control/avoid_numpy.py, `step_numpy`) as four
kernels, one robot (or pair) at a time in the order of the expressions they replace:

- `prologue_kernel`: the others' margins and shares, the tracking-error peak
  (`guards.error_peak`), the carrots of the rows at rest, the goal occupancy, the
  preferred velocities and the centre distances to every neighbour;
- `gather_kernel`: the K nearest neighbours' relative positions, velocities, combined
  radii and shares (after numpy's `argsort` of those distances: its order, ties included,
  is kept);
- (the velocity: `orca_kernel.choose_kernel`, or numpy's `sample_velocity`)
- `finish_kernel`: the carrot step (`avoid_kernel.unicycle_kernel`), the brake, the leash
  (`guards.leash`), the carrots' new state and their history.

tests/control/test_kernels.py checks the step against `step_numpy` tick by tick.
m, s, m/s, rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from soccer.control.avoid_kernel import occupied_kernel, unicycle_kernel
from soccer.control.kernels import _max, _min, wrap

BIG = np.finfo(np.float64).max


@njit(cache=True)
def _nan_to_num(x):  # type: ignore[no-untyped-def]
    if x != x:
        return 0.0
    if x == math.inf:
        return BIG
    if x == -math.inf:
        return -BIG
    return x


@njit(cache=True)
def _gap(ax, ay, bx, by):  # type: ignore[no-untyped-def]
    g = math.hypot(ax - bx, ay - by)
    return g if math.isfinite(g) else math.inf


@njit(cache=True)
def _own_gaps(a, world, out):  # type: ignore[no-untyped-def]
    """out (N, N): `_gap` between rows of a, inf on the diagonal and across worlds (the
    matrix is symmetric: hypot(-x, -y) is hypot(x, y), a - b is -(b - a))."""
    n = a.shape[0]
    for i in range(n):
        out[i, i] = math.inf
        for j in range(i + 1, n):
            g = math.inf if world[i] != world[j] else _gap(a[i, 0], a[i, 1], a[j, 0], a[j, 1])
            out[i, j] = g
            out[j, i] = g


@njit(cache=True)
def prologue_kernel(run, pose, nom_now, nom_next, goal, nominal_done, oxy, ovel, span, peer,  # type: ignore[no-untyped-def]
                    moving, oexcess, behind, has_behind, xy, heading, speed, on_nominal,
                    error, world, T, radius_m, margin_m, other_margin_m, other_uncertainty,
                    other_share, decay_m, rejoin_s, catchup):
    """The first half of `step_numpy`, up to the velocity choice. Updates the carrot
    state (xy, heading, speed, on_nominal) of rows at rest and `error` in place; returns
    (excess, omargin, oshare, ox, vel_i, blocked, p1, off, v_pref, dist (N, N + M),
    min gap)."""
    n, mo = xy.shape[0], oxy.shape[0]
    omargin, oshare, ox = np.empty(mo), np.empty(mo), np.empty(mo)
    for j in range(mo):
        pad = other_uncertainty * math.hypot(ovel[j, 0], ovel[j, 1]) * span[j]
        omargin[j] = margin_m if peer[j] else other_margin_m + pad
        mv = moving[j] and peer[j]
        oshare[j] = 0.5 if mv else (1.0 if peer[j] else other_share)
        ox[j] = _nan_to_num(oexcess[j])
    excess = np.empty(n)
    for i in range(n):
        if has_behind:
            b = _nan_to_num(behind[i]) if run[i] else 0.0
            error[i] = _max(b, error[i] - decay_m)
        excess[i] = _max(0.0, error[i] - 0.5 * margin_m)
        if not run[i]:
            xy[i, 0], xy[i, 1] = pose[i, 0], pose[i, 1]
            heading[i] = _nan_to_num(pose[i, 2])
            speed[i] = 0.0
            on_nominal[i] = True
    vel_i = np.empty((n, 2))
    for i in range(n):
        vel_i[i, 0] = speed[i] * math.cos(heading[i])
        vel_i[i, 1] = speed[i] * math.sin(heading[i])
    done = np.empty(n, dtype=np.bool_)
    for i in range(n):
        done[i] = nominal_done[i] and run[i]
    reach = np.empty(n + mo)
    for j in range(n + mo):
        reach[j] = 2 * radius_m + (margin_m if j < n else omargin[j - n])
    blocked, target = occupied_kernel(goal, done, xy, oxy, reach, world)
    p1 = np.empty((n, 2))
    off = np.empty((n, 2))
    v_pref = np.empty((n, 2))
    for i in range(n):
        for c in range(2):
            a = target[i, c] if blocked[i] else nom_now[i, c]
            b = target[i, c] if blocked[i] else nom_next[i, c]
            p1[i, c] = b
            off[i, c] = a - xy[i, c] if run[i] else 0.0
            v_pref[i, c] = (b - a) / T + off[i, c] / rejoin_s if run[i] else 0.0
        sp = math.hypot(v_pref[i, 0], v_pref[i, 1])
        f = _min(1.0, catchup / _max(sp, 1e-12))
        for c in range(2):
            v_pref[i, c] = _nan_to_num(v_pref[i, c] * f)
    m = n + mo
    dist = np.empty((n, m))
    _own_gaps(xy, world, dist[:, :n])
    gap = np.empty(n)
    for i in range(n):
        g = math.inf
        for j in range(m):
            if j >= n:
                dist[i, j] = _gap(oxy[j - n, 0], oxy[j - n, 1], xy[i, 0], xy[i, 1])
            g = _min(g, dist[i, j])
        gap[i] = g
    return excess, omargin, oshare, ox, vel_i, blocked, p1, off, v_pref, dist, gap


@njit(cache=True)
def gather_kernel(idx, dist, xy, oxy, vel_i, ovel, run, excess, omargin, ox, oshare,  # type: ignore[no-untyped-def]
                  radius_m, margin_m, sense_m):
    """(rel (N, K, 2), vj (N, K, 2), radius (N, K), share (N, K), valid (N, K)) of the
    neighbours idx (N, K) (the nearest first): `avoid_numpy.neighbours_numpy`."""
    n, k = idx.shape
    rel = np.zeros((n, k, 2))
    vj = np.zeros((n, k, 2))
    radius = np.empty((n, k))
    share = np.empty((n, k))
    valid = np.empty((n, k), dtype=np.bool_)
    for i in range(n):
        for q in range(k):
            j = idx[i, q]
            ok = dist[i, j] <= sense_m
            valid[i, q] = ok
            own = j < n
            if own:
                extra = margin_m + excess[j]
                sh = 0.5 if run[j] else 1.0
            else:
                extra = omargin[j - n] + ox[j - n]
                sh = oshare[j - n]
            radius[i, q] = 2 * radius_m + extra + excess[i]
            share[i, q] = sh
            if ok:
                if own:
                    rel[i, q, 0], rel[i, q, 1] = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
                    if run[j]:
                        vj[i, q, 0], vj[i, q, 1] = vel_i[j, 0], vel_i[j, 1]
                else:
                    rel[i, q, 0] = oxy[j - n, 0] - xy[i, 0]
                    rel[i, q, 1] = oxy[j - n, 1] - xy[i, 1]
                    vj[i, q, 0], vj[i, q, 1] = ovel[j - n, 0], ovel[j - n, 1]
    return rel, vj, radius, share, valid


@njit(cache=True)
def brake_kernel(xy, xy_next, speed_next, run, others_next, world, excess, omargin, ox,  # type: ignore[no-untyped-def]
                 radius_m, margin_m, brake_accel):
    """(stop, slow) as `avoid_numpy.brake_numpy`: up to three rounds, each stopping the
    rows whose move would come inside a neighbour's limit (and closer than now)."""
    n, mo = xy.shape[0], others_next.shape[0]
    base = 2 * radius_m + 0.5 * margin_m
    stop = np.zeros(n, dtype=np.bool_)
    slow = np.zeros(n, dtype=np.bool_)
    more = np.zeros(n, dtype=np.bool_)
    nxt = np.empty((n, 2))
    old, new = np.empty((n, n)), np.empty((n, n))
    _own_gaps(xy, world, old)
    old_o = np.empty((n, mo))
    for i in range(n):
        for j in range(mo):
            old_o[i, j] = _gap(xy[i, 0], xy[i, 1], others_next[j, 0], others_next[j, 1])
    for _ in range(3):
        for i in range(n):
            src = xy if (stop[i] or not run[i]) else xy_next
            nxt[i, 0], nxt[i, 1] = src[i, 0], src[i, 1]
        _own_gaps(nxt, world, new)
        any_more = False
        for i in range(n):
            reach = speed_next[i] * speed_next[i] / (2.0 * brake_accel)
            s_i, b_i = False, False
            for j in range(n):
                if new[i, j] < old[i, j] - 1e-9:  # closing (never on the diagonal: inf)
                    lim = base + excess[i] + excess[j]
                    b_i |= new[i, j] < lim
                    s_i |= new[i, j] < lim + reach
            for j in range(mo):
                g = _gap(nxt[i, 0], nxt[i, 1], others_next[j, 0], others_next[j, 1])
                if g < old_o[i, j] - 1e-9:
                    lim = 2 * radius_m + 0.5 * omargin[j] + excess[i] + ox[j]
                    b_i |= g < lim
                    s_i |= g < lim + reach
            slow[i] = run[i] and s_i
            more[i] = run[i] and not stop[i] and b_i
            any_more |= more[i]
        if not any_more:
            break
        for i in range(n):
            stop[i] |= more[i]
    for i in range(n):
        slow[i] = slow[i] and not stop[i]
    return stop, slow


@njit(cache=True)
def _leash_one(x0, y0, x1, y1, ex, ey, b, has_behind, leash_m):  # type: ignore[no-untyped-def]
    """(lag over the leash and moving away, speed factor) of one carrot (`guards.leash`)."""
    lag = math.hypot(x1 - ex, y1 - ey)
    now = math.hypot(x0 - ex, y0 - ey)
    if not (math.isfinite(lag) and math.isfinite(now)):
        lag, now = 0.0, 0.0
    away = lag > now
    if has_behind:
        b = b if math.isfinite(b) else 0.0
        moving = math.hypot(x1 - x0, y1 - y0) > 1e-9
        away = away or ((b > lag) and moving)
        lag = _max(lag, b)
    factor = _min(_max(2.0 - lag / leash_m, 0.0), 1.0)
    return lag > leash_m and away, factor


@njit(cache=True)
def finish_kernel(t, v, v_pref, run, nom_now, nom_next, nom_vel, p1, off, blocked,  # type: ignore[no-untyped-def]
                  nominal_done, gap, estimate, has_estimate, behind, has_behind, oxy, ovel,
                  world, excess, omargin, ox, xy, heading, speed, on_nominal, ht, hxy, head,
                  brake, T, radius_m, margin_m, max_turn, max_accel, catchup, brake_accel,
                  sense_m, leash_m, x_lo, x_hi, y_lo, y_hi):
    """The second half of `step_numpy`, from the chosen velocity v (N, 2) on: updates the
    carrot state and writes history row `head`; returns (ref_next, ref_vel, shaped,
    constrained, wait). brake: run the brake (every method but `none`)."""
    n = xy.shape[0]
    constrained = np.empty(n, dtype=np.bool_)
    snap = np.empty(n, dtype=np.bool_)
    passing = np.empty(n, dtype=np.bool_)
    for i in range(n):
        constrained[i] = run[i] and math.hypot(v[i, 0] - v_pref[i, 0],
                                               v[i, 1] - v_pref[i, 1]) > 1e-9
        gap_nom = math.hypot(off[i, 0], off[i, 1])
        close = gap_nom < 2e-3 and abs(wrap(nom_now[i, 2] - heading[i])) < 0.05
        done = nominal_done[i] and run[i]
        snap[i] = done and gap_nom < 0.01 and not constrained[i] and not blocked[i]
        close = close or (snap[i] and abs(wrap(nom_next[i, 2] - heading[i])) < 0.05)
        passing[i] = run[i] and not constrained[i] and not blocked[i] and (on_nominal[i]
                                                                           or close)
    xy_new, h_new, s_new, dh = unicycle_kernel(v, nom_next, constrained, blocked, xy, heading,
                                               speed, T, max_turn * T, max_accel * T, catchup,
                                               x_lo, x_hi, y_lo, y_hi)
    xy_next = np.empty((n, 2))
    s_next = np.empty(n)
    for i in range(n):
        for c in range(2):
            xy_next[i, c] = p1[i, c] if passing[i] else xy_new[i, c]
        s_next[i] = nom_vel[i, 0] if passing[i] else s_new[i]
    if brake:
        o_next = np.empty_like(oxy)
        for j in range(oxy.shape[0]):
            for c in range(2):
                o_next[j, c] = oxy[j, c] + ovel[j, c] * T
        stop, slow = brake_kernel(xy, xy_next, s_next, run, o_next, world, excess, omargin,
                                  ox, radius_m, margin_m, brake_accel)
    else:
        stop, slow = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
    wait = np.zeros(n, dtype=np.bool_)
    ref_next = nom_next.copy()
    ref_vel = nom_vel.copy()
    shaped = np.empty(n, dtype=np.bool_)
    for i in range(n):
        f = 1.0
        if has_estimate and leash_m > 0:
            w, f = _leash_one(xy[i, 0], xy[i, 1], xy_next[i, 0], xy_next[i, 1],
                              estimate[i, 0], estimate[i, 1], behind[i], has_behind, leash_m)
            wait[i] = run[i] and not stop[i] and gap[i] <= sense_m and w
        was = passing[i]
        passing[i] = was and not (stop[i] or slow[i] or wait[i])
        if slow[i]:  # decelerate along the new heading
            s_slow = _max(speed[i] - brake_accel * T, 0.0)
            s_new[i] = _min(s_new[i], s_slow)
            ds = 0.5 * (speed[i] + s_new[i]) * T
            hm = heading[i] + 0.5 * dh[i]
            xy_new[i, 0] = xy[i, 0] + ds * math.cos(hm)
            xy_new[i, 1] = xy[i, 1] + ds * math.sin(hm)
        if stop[i]:
            s_new[i], xy_new[i, 0], xy_new[i, 1] = 0.0, xy[i, 0], xy[i, 1]
        if wait[i]:  # along its heading, slower, at the leash's factor
            s_new[i] = f * _min(s_new[i], nom_vel[i, 0] if was else s_new[i])
            d = s_new[i] * T
            xy_new[i, 0] = xy[i, 0] + d * math.cos(h_new[i])
            xy_new[i, 1] = xy[i, 1] + d * math.sin(h_new[i])
        shaped[i] = run[i] and not passing[i]
        if shaped[i] and snap[i] and not stop[i]:  # onto the goal, then turn on the spot
            xy_new[i, 0], xy_new[i, 1], s_new[i] = p1[i, 0], p1[i, 1], 0.0
            dh[i] = _min(_max(wrap(nom_next[i, 2] - heading[i]), -max_turn * T), max_turn * T)
            h_new[i] = wrap(heading[i] + dh[i])
        if shaped[i]:
            ref_next[i, 0], ref_next[i, 1], ref_next[i, 2] = xy_new[i, 0], xy_new[i, 1], h_new[i]
            ref_vel[i, 0], ref_vel[i, 1] = s_new[i], dh[i] / T
            xy[i, 0], xy[i, 1], heading[i], speed[i] = (xy_new[i, 0], xy_new[i, 1], h_new[i],
                                                        s_new[i])
        elif passing[i]:
            xy[i, 0], xy[i, 1] = p1[i, 0], p1[i, 1]
            heading[i], speed[i] = nom_next[i, 2], nom_vel[i, 0]
        on_nominal[i] = passing[i] or not run[i]
    ht[head] = t + T
    for i in range(n):
        for c in range(2):
            hxy[head, i, c] = p1[i, c] if (not run[i] and math.isfinite(p1[i, c])) else xy[i, c]
    return ref_next, ref_vel, shaped, constrained, wait
