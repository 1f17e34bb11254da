"""Compiled per-robot arithmetic of the loop step (numba `@njit(cache=True)`; pure).

The loop step is a few hundred small array operations per tick; for the 1-32 robots of a
field their per-call overhead, not the arithmetic, is the cost (docs/control.md, "Speed of
the loop step"). These kernels do the same arithmetic, in the same order, one robot at a
time in compiled loops, and are called from the pure functions and classes that own the
meaning (names from the paper there):

- `odometry_at`, `record_step`: the model odometry of `soccer.control.predictor.CommandHistory`
  (wheel response + exact arcs, eq. 9), `rollout_kernel` and `delay_aware_kernel` the
  delay-aware predictions built on it (eq. 10 in SE(2));
- in `soccer.control.law_kernels`: `fuzzy_kernel` (the Mamdani engine of
  `soccer.control.fuzzy`, Table I, three defuzzifications), `validate` (the checks of
  `ControllerBase.prepare`) and `pfc_delay_command` (the pfc-delay law of
  `soccer.control.controllers.PfcDelayCtl`, the speed limit and the wheel limit);
- `supervise`, `goal_errors_kernel`: the state machine of `soccer.control.supervisor`;
- `ref_sample`: the reference lookup of `soccer.control.refbank.RefBank`.

`wrap` is `soccer.kernel.kinematics.wrap_angle` for one float (same fmod and one-turn
corrections, bit for bit; tests/control/test_kernels.py checks it), and `_max`/`_min`
propagate NaN as numpy's maximum/minimum do. Compiled code is cached on disk next to this
module or in `NUMBA_CACHE_DIR` (the container sets it, docker/Dockerfile); `warm_up`
compiles (or loads) every kernel, which the control service does before it is ready.
Times in s, poses (x m, y m, theta rad), wheel speeds rad/s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

PI = math.pi
TWO_PI = 2.0 * math.pi
IDLE, TRACKING, HOLDING, STALE, ESTOP = 0, 1, 2, 3, 4  # soccer.control.supervisor


@njit(cache=True)
def wrap(a: float) -> float:
    """`soccer.kernel.kinematics.wrap_angle` of one angle (rad) to (-pi, pi]."""
    if -PI < a <= PI:  # fmod and the corrections leave it as it is (-0.0 becomes 0.0)
        return a + 0.0
    w = np.fmod(a, TWO_PI)
    if w > PI:
        w -= TWO_PI
    w += TWO_PI if w <= -PI else 0.0
    return w


@njit(cache=True)
def _max(a: float, b: float) -> float:
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True)
def _min(a: float, b: float) -> float:
    if a != a or b != b:
        return a + b
    return a if a <= b else b


# -- the model odometry (soccer/control/predictor.py) ------------------------------------
@njit(cache=True)
def _advance_row(wl, wr, cl, cr, x, y, th, dt, n_sub, neg_inv_tau, acc_w, k_v, k_th):  # type: ignore[no-untyped-def]
    """`CommandHistory._advance` for one robot: (wheel speeds, odometry pose) after dt."""
    h = dt / n_sub
    for _ in range(n_sub):
        sl, sr = cl - wl, cr - wr
        if neg_inv_tau != 0.0:
            f = 1.0 - math.exp(h * neg_inv_tau)
            sl, sr = sl * f, sr * f
        lim = h * acc_w
        w1l = wl + _min(_max(sl, -lim), lim)
        w1r = wr + _min(_max(sr, -lim), lim)
        s0, s1 = wl + w1l, wr + w1r
        v = k_v * (s0 + s1)
        dth = (k_th * h) * (s1 - s0)
        half = 0.5 * dth
        if half == 0.0:
            chord = v * h * 1.0
        else:
            chord = v * h * (math.sin(half) / half)
        mid = th + half
        x = x + chord * math.cos(mid)
        y = y + chord * math.sin(mid)
        th = th + dth
        wl, wr = w1l, w1r
    return wl, wr, x, y, th


@njit(cache=True)
def record_step(wheels, cmd, odom, j, c, dt, fresh, n_sub, neg_inv_tau, acc_w, k_v, k_th):  # type: ignore[no-untyped-def]
    """Column c of the ring from column j advanced by dt (s) (`CommandHistory.record`)."""
    for i in range(wheels.shape[0]):
        wl, wr, x, y, th = _advance_row(
            wheels[i, j, 0], wheels[i, j, 1], cmd[i, j, 0], cmd[i, j, 1],
            odom[i, j, 0], odom[i, j, 1], odom[i, j, 2], dt, n_sub, neg_inv_tau, acc_w, k_v, k_th)
        if fresh[i]:
            wl, wr = 0.0, 0.0
        wheels[i, c, 0], wheels[i, c, 1] = wl, wr
        odom[i, c, 0], odom[i, c, 1], odom[i, c, 2] = x, y, th


@njit(cache=True)
def _odom_row(ts, idx, n_rec, t_ring, valid_from, wheels, cmd, odom, i, q,  # type: ignore[no-untyped-def]
              n_sub, neg_inv_tau, acc_w, k_v, k_th):
    q = _max(_max(q, valid_from[i]), ts[0])
    # searchsorted(ts, q, side="right") - 1 (NaN sorts last)
    if q != q:
        k = n_rec - 1
    else:
        lo, hi = 0, n_rec
        while lo < hi:
            mid = (lo + hi) // 2
            if ts[mid] <= q:
                lo = mid + 1
            else:
                hi = mid
        k = lo - 1
    col = idx[min(max(k, 0), n_rec - 1)]
    dt = q - t_ring[col]
    _, _, x, y, th = _advance_row(
        wheels[i, col, 0], wheels[i, col, 1], cmd[i, col, 0], cmd[i, col, 1],
        odom[i, col, 0], odom[i, col, 1], odom[i, col, 2], dt, n_sub, neg_inv_tau, acc_w,
        k_v, k_th)
    return x, y, th


@njit(cache=True)
def _ring(t_ring, head, count):  # type: ignore[no-untyped-def]
    cap = t_ring.shape[0]
    n_rec = min(count, cap)
    idx = np.empty(n_rec, dtype=np.int64)
    ts = np.empty(n_rec)
    for j in range(n_rec):
        idx[j] = (head - n_rec + j) % cap
        ts[j] = t_ring[idx[j]]
    return idx, ts, n_rec


@njit(cache=True)
def odometry_at(t_ring, head, count, valid_from, wheels, cmd, odom, tq,  # type: ignore[no-untyped-def]
                n_sub, neg_inv_tau, acc_w, k_v, k_th):
    """`CommandHistory.odometry_at`: odometry poses (M, 3) at times tq (M,), robot m mod N."""
    idx, ts, n_rec = _ring(t_ring, head, count)
    n = wheels.shape[0]
    out = np.empty((tq.shape[0], 3))
    for m in range(tq.shape[0]):
        out[m, 0], out[m, 1], out[m, 2] = _odom_row(
            ts, idx, n_rec, t_ring, valid_from, wheels, cmd, odom, m % n, tq[m],
            n_sub, neg_inv_tau, acc_w, k_v, k_th)
    return out


@njit(cache=True)
def rollout_kernel(t_ring, head, count, valid_from, fresh, wheels, cmd, odom, pose, t_capture,  # type: ignore[no-untyped-def]
                   t_target, n_sub, neg_inv_tau, acc_w, k_v, k_th):
    """`soccer.control.predictor.rollout` (history not empty)."""
    idx, ts, n_rec = _ring(t_ring, head, count)
    n = pose.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        if fresh[i]:
            out[i, 0], out[i, 1], out[i, 2] = pose[i, 0], pose[i, 1], pose[i, 2]
            continue
        tc = _min(t_capture[i], t_target)
        cx, cy, cth = _odom_row(ts, idx, n_rec, t_ring, valid_from, wheels, cmd, odom, i, tc,
                                n_sub, neg_inv_tau, acc_w, k_v, k_th)
        tx, ty, tth = _odom_row(ts, idx, n_rec, t_ring, valid_from, wheels, cmd, odom, i,
                                t_target, n_sub, neg_inv_tau, acc_w, k_v, k_th)
        dx, dy = tx - cx, ty - cy
        c, s = math.cos(cth), math.sin(cth)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        cm, sm = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        out[i, 0] = pose[i, 0] + cm * lx - sm * ly
        out[i, 1] = pose[i, 1] + sm * lx + cm * ly
        out[i, 2] = wrap(pose[i, 2] + (tth - cth))
    return out


@njit(cache=True)
def delay_aware_kernel(t_ring, head, count, valid_from, h_fresh, wheels, cmd, odom,  # type: ignore[no-untyped-def]
                       T, known, last_tc, pose, t_capture, t_target, ok, gain, gain_theta,
                       snap_m, snap_rad, n_sub, neg_inv_tau, acc_w, k_v, k_th):
    """`soccer.control.predictor.DelayAwarePredictor.predict` (history not empty, a gain
    below 1): updates T, known, last_tc in place, returns the prediction (N, 3)."""
    idx, ts, n_rec = _ring(t_ring, head, count)
    n = pose.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        tc = _min(t_capture[i], t_target)
        ox, oy, oth = _odom_row(ts, idx, n_rec, t_ring, valid_from, wheels, cmd, odom, i, tc,
                                n_sub, neg_inv_tau, acc_w, k_v, k_th)
        qx, qy, qth = _odom_row(ts, idx, n_rec, t_ring, valid_from, wheels, cmd, odom, i,
                                t_target, n_sub, neg_inv_tau, acc_w, k_v, k_th)
        fresh = h_fresh[i] or not known[i]
        new = ok[i] and (fresh or tc != last_tc[i])
        c, s = math.cos(T[i, 2]), math.sin(T[i, 2])
        px = c * ox - s * oy + T[i, 0]
        py = s * ox + c * oy + T[i, 1]
        pth = wrap(oth + T[i, 2])
        dx, dy = pose[i, 0] - px, pose[i, 1] - py
        dth = wrap(pose[i, 2] - pth)
        big = (math.hypot(dx, dy) > snap_m) or (abs(dth) > snap_rad) or fresh
        g = (1.0 if big else gain) if new else 0.0
        g_th = (1.0 if big else gain_theta) if new else 0.0
        a = g_th * dth
        ca, sa = math.cos(a), math.sin(a)
        rx, ry = T[i, 0] - px, T[i, 1] - py
        T[i, 0] = px + ca * rx - sa * ry + g * dx
        T[i, 1] = py + sa * rx + ca * ry + g * dy
        T[i, 2] = T[i, 2] + a
        if ok[i]:
            known[i] = True
            last_tc[i] = tc
        if not known[i]:
            out[i, 0], out[i, 1], out[i, 2] = pose[i, 0], pose[i, 1], pose[i, 2]
            continue
        c, s = math.cos(T[i, 2]), math.sin(T[i, 2])
        out[i, 0] = c * qx - s * qy + T[i, 0]
        out[i, 1] = s * qx + c * qy + T[i, 1]
        out[i, 2] = wrap(qth + T[i, 2])
    return out


# -- the supervisor (soccer/control/supervisor.py) ---------------------------------------
@njit(cache=True)
def goal_errors_kernel(pose, goal):  # type: ignore[no-untyped-def]
    """`soccer.control.supervisor.goal_errors`: (distance m, |heading error| rad)."""
    n = pose.shape[0]
    dist = np.empty(n)
    head = np.empty(n)
    for i in range(n):
        dist[i] = math.hypot(goal[i, 0] - pose[i, 0], goal[i, 1] - pose[i, 1])
        head[i] = abs(wrap(goal[i, 2] - pose[i, 2]))
    return dist, head


@njit(cache=True)
def supervise(t, t_capture, has_goal, new_goal, ref_done, dist, head, estop, seen, use_seen,  # type: ignore[no-untyped-def]
              prev, seen_prev, max_age, tol_m, tol_rad, release, reapproach_m):
    """`Supervisor.step` for N robots: (state, replan, reset, reapproach); updates
    seen_prev in place as the supervisor's `_seen_done`."""
    n = prev.shape[0]
    state = np.empty(n, dtype=np.int8)
    replan = np.zeros(n, dtype=np.bool_)
    reset = np.empty(n, dtype=np.bool_)
    reap = np.zeros(n, dtype=np.bool_)
    off_m = max(tol_m, reapproach_m)
    for i in range(n):
        tc = t_capture[i]
        fresh = math.isfinite(tc) and (t - tc <= max_age)
        p = prev[i]
        s = IDLE
        if estop:
            s = ESTOP
        else:
            goal = has_goal[i]
            if goal and not fresh:
                s = STALE
            live = goal and fresh
            within = dist[i] <= tol_m and head[i] <= tol_rad
            pushed = dist[i] > release * tol_m or head[i] > release * tol_rad
            restart = live and ((new_goal[i] and goal) or p == IDLE or p == STALE or p == ESTOP)
            at_goal = restart and within
            restart = restart and not within
            was_tracking = live and not restart and p == TRACKING
            was_holding = live and not restart and p == HOLDING
            rp = restart or (was_holding and pushed)
            if use_seen:
                first = seen[i] and not seen_prev[i]
                seen_prev[i] = seen[i]
                reap[i] = was_tracking and ref_done[i] and first and dist[i] > off_m
                rp = rp or reap[i]
            replan[i] = rp
            if rp:
                s = TRACKING
            if was_tracking:
                s = HOLDING if (ref_done[i] and within) else TRACKING
            if (was_holding and not pushed) or at_goal:
                s = HOLDING
        state[i] = s
        reset[i] = replan[i] or s != p
    return state, replan, reset, reap


# -- the reference lookup (soccer/control/refbank.py) ------------------------------------
@njit(cache=True)
def ref_sample(t, t0, dt, k, off, valid, table_pose, table_vel):  # type: ignore[no-untyped-def]
    """`RefBank.sample` at per-slot times t (N,): poses (N, 3), (v, omega) (N, 2)."""
    n = t0.shape[0]
    pose = np.empty((n, 3))
    vel = np.empty((n, 2))
    for i in range(n):
        km1 = k[i] - 1.0
        u = (t[i] - t0[i]) / dt
        u = _min(_max(u, 0.0), km1)
        if not math.isfinite(u):
            u = 0.0
        i0 = min(int(u), k[i] - 2)
        f = u - i0
        a = off[i] + i0
        for c in range(3):
            p0 = table_pose[a, c]
            pose[i, c] = p0 + f * (table_pose[a + 1, c] - p0)
        pose[i, 2] = wrap(pose[i, 2])
        for c in range(2):
            v0 = table_vel[a, c]
            vel[i, c] = v0 + f * (table_vel[a + 1, c] - v0) if valid[i] else 0.0
    return pose, vel


@njit(cache=True)
def tracking_error(t_capture, pose, seg_t0, period, t0, dt, k, off, valid, table_pose):  # type: ignore[no-untyped-def]
    """|reference(t_capture) - measured| in the plane per slot, m (`ControlLoop.tick`);
    NaN for a frame taken before the slot's current reference's first sample (seg_t0 +
    period) or without a reference or pose."""
    n = t0.shape[0]
    out = np.empty(n)
    for i in range(n):
        u = (t_capture[i] - t0[i]) / dt
        u = _min(_max(u, 0.0), k[i] - 1.0)
        if not math.isfinite(u):
            u = 0.0
        i0 = min(int(u), k[i] - 2)
        f = u - i0
        a = off[i] + i0
        x0, y0 = table_pose[a, 0], table_pose[a, 1]
        x = x0 + f * (table_pose[a + 1, 0] - x0)
        y = y0 + f * (table_pose[a + 1, 1] - y0)
        out[i] = math.hypot(x - pose[i, 0], y - pose[i, 1])
        if t_capture[i] < seg_t0[i] + period:
            out[i] = math.nan
    return out


@njit(cache=True)
def zero_nonfinite(v, w, wl, wr):  # type: ignore[no-untyped-def]
    """Never send NaN to a robot: non-finite commands become 0 (in place)."""
    for a in (v, w, wl, wr):
        for i in range(a.shape[0]):
            if not math.isfinite(a[i]):
                a[i] = 0.0


@njit(cache=True)
def speed_passes(v, ds, accel):  # type: ignore[no-untyped-def]
    """The forward and backward passes of `soccer.control.reference._profile` (in place):
    each node's speed (m/s) no more than what `accel` (m/s^2) reaches from the node before,
    then from the node after, over ds (m); the same arithmetic and order as its loops."""
    for k in range(1, v.shape[0]):
        reach = math.sqrt(v[k - 1] ** 2 + 2 * accel * ds[k - 1])
        if reach < v[k]:
            v[k] = reach
    for k in range(v.shape[0] - 2, -1, -1):
        reach = math.sqrt(v[k + 1] ** 2 + 2 * accel * ds[k])
        if reach < v[k]:
            v[k] = reach
