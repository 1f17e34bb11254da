"""Compiled per-robot arithmetic of the loop step (numba `@njit(cache=True)`; pure).

The loop step is a few hundred small array operations per tick; for the 1-32 robots of a
field their per-call overhead, not the arithmetic, is the cost (docs/control.md, "Speed of
the loop step"). These kernels do the same arithmetic, in the same order, one robot at a
time in compiled loops, and are called from the pure functions and classes that own the
meaning (names from the paper there):

- `odometry_at`, `record_step`: the model odometry of `soccer.control.predictor.CommandHistory`
  (wheel response + exact arcs, eq. 9), `rollout_kernel` and `delay_aware_kernel` the
  delay-aware predictions built on it (eq. 10 in SE(2));
- `fuzzy_kernel`: the Mamdani engine of `soccer.control.fuzzy` (Table I, three
  defuzzifications);
- `pfc_delay_command`: the pfc-delay law (`soccer.control.controllers.PfcDelayCtl`), the
  speed limit and the wheel limit (`soccer.control.step.ControllerBase`);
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
TIE_TOL = 1e-9  # soccer.control.fuzzy.TIE_TOL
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


# -- the fuzzy engine (soccer/control/fuzzy.py) ------------------------------------------
@njit(cache=True)
def _centroid_row(s, c, w):  # type: ignore[no-untyped-def]
    tot = 0.0
    first = 0.0
    for j in range(6):
        a, b = s[j], s[j + 1]
        h = _min(_min(a, b), 0.5)
        p = 1.0 - a
        i1 = a * p + 0.5 * a * a
        i2 = b - 0.5 * b * b
        i3 = h - h * h
        m1 = 0.5 * a * p * p + 0.5 * a * a - a * a * a / 3.0  # (numpy's a**3 within 1 ulp)
        m2 = b * b * b / 3.0 + 0.5 * b * (1.0 - b * b)
        m3 = 0.5 * i3
        area = i1 + i2 - i3
        mom = m1 + m2 - m3
        tot += area
        first += c[j] * area * w + mom * w * w
    tot = tot * w
    return first / tot if tot > 0 else 0.0


@njit(cache=True)
def _mom_row(s, c, w, U):  # type: ignore[no-untyped-def]
    m = s[0]
    for j in range(1, 7):
        m = _max(m, s[j])
    if not m > 0:
        return 0.0
    half = w * (1.0 - m)
    top = np.empty(7, dtype=np.bool_)
    lo = np.empty(7)
    hi = np.empty(7)
    length = 0.0
    moment = 0.0
    pts = 0.0
    n_top = 0
    for j in range(7):
        top[j] = s[j] >= m * (1.0 - TIE_TOL)
        lo[j] = _min(_max(c[j] - half, -U), U)
        hi[j] = _min(_max(c[j] + half, -U), U)
        if top[j]:
            length += hi[j] - lo[j]
            moment += 0.5 * (hi[j] * hi[j] - lo[j] * lo[j])
            pts += c[j]
            n_top += 1
    ov = 0.0
    ovm = 0.0
    for j in range(6):
        olo, ohi = lo[j + 1], hi[j]
        if top[j] and top[j + 1] and ohi > olo:
            ov += ohi - olo
            ovm += 0.5 * (ohi * ohi - olo * olo)
    tot = length - ov
    mom = moment - ovm
    if tot > 1e-12:
        return mom / tot
    return pts / max(n_top, 1)


@njit(cache=True)
def _defuzz(s, c, w, method):  # type: ignore[no-untyped-def]
    if method == 0:
        return _mom_row(s, c, w, 1.0)
    if method == 1:
        return _centroid_row(s, c, w)
    tot = 0.0
    num = 0.0
    for j in range(7):
        tot += s[j]
        num += s[j] * c[j]
    return num / tot if tot > 0 else 0.0


@njit(cache=True)
def _infer_row(et, ed, w_theta, w_d, a_theta, a_d, cons, c, w, method, v_half, w_half,  # type: ignore[no-untyped-def]
               mu, agg):
    """Crisp (V, omega) of one robot: `FuzzyController.infer` on the unit universe.
    cons (R, 2): each rule's omega set (0-6) and V set (7-13) in the aggregate; a rule's
    strength clips its sets, max aggregation (as max over rules of strength x one-hot)."""
    z0 = _min(_max(et / w_theta, -3.0), 3.0)
    z1 = _min(_max(ed / w_d, -3.0), 3.0)
    for k in range(7):
        mu[0, k] = _max(0.0, 1.0 - abs(z0 - (k - 3.0)))
        mu[1, k] = _max(0.0, 1.0 - abs(z1 - (k - 3.0)))
    mu[0, 7] = 1.0
    mu[1, 7] = 1.0
    agg[:] = 0.0
    for r in range(a_theta.shape[0]):
        f = _min(mu[0, a_theta[r]], mu[1, a_d[r]])
        for j in (cons[r, 0], cons[r, 1]):
            agg[j] = _max(agg[j], f)
    v = _defuzz(agg[7:], c, w, method) * v_half
    om = _defuzz(agg[:7], c, w, method) * w_half
    return v, om


@njit(cache=True)
def fuzzy_kernel(et, ed, w_theta, w_d, a_theta, a_d, cons, c, w, method, v_half, w_half):  # type: ignore[no-untyped-def]
    """`FuzzyController.infer` for N robots: (V (N,), omega (N,))."""
    n = et.shape[0]
    v = np.empty(n)
    om = np.empty(n)
    mu = np.empty((2, 8))
    agg = np.empty(14)
    for i in range(n):
        v[i], om[i] = _infer_row(et[i], ed[i], w_theta, w_d, a_theta, a_d, cons, c, w, method,
                                 v_half, w_half, mu, agg)
    return v, om


# -- the step (soccer/control/step.py) and the pfc-delay law (controllers.py) -------------
@njit(cache=True)
def validate(t, pose, tc, ref, rv, gl):  # type: ignore[no-untyped-def]
    """`ControllerBase.prepare`'s checks: (ok, pose, t_capture, goal) with rows not run
    zeroed (t_capture = t) and missing goal parts taken from the reference."""
    n = pose.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    p = np.empty((n, 3))
    t_c = np.empty(n)
    g = np.empty((n, 3))
    for i in range(n):
        good = math.isfinite(tc[i]) and math.isfinite(rv[i, 0]) and math.isfinite(rv[i, 1])
        for k in range(3):
            good = good and math.isfinite(pose[i, k]) and math.isfinite(ref[i, k])
        ok[i] = good
        t_c[i] = tc[i] if good else t
        for k in range(3):
            p[i, k] = pose[i, k] if good else 0.0
            r = ref[i, k] if good else 0.0
            g[i, k] = gl[i, k] if math.isfinite(gl[i, k]) else r
    return ok, p, t_c, g


@njit(cache=True)
def pfc_delay_command(all_ok, ok_in, yc, ref, rv, ahead, lateral_gain, lateral_fade, gain_theta,  # type: ignore[no-untyped-def]
                      gain_d, feedforward, max_speed, r, L, max_wheel, w_theta, w_d, a_theta,
                      a_d, cons, c, w, method, v_half, w_half):
    """`ControllerBase.command` with `PfcDelayCtl`'s target and law for N robots: (ok,
    (v, omega, omega_left, omega_right) (N, 4), error (N, 4)); rows not ok get zero
    commands. all_ok: every row passed `prepare` (then, as there, the reference is not
    checked again)."""
    n = yc.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    out = np.empty((n, 4))
    err = np.empty((n, 4))
    mu = np.empty((2, 8))
    agg = np.empty(14)
    for i in range(n):
        run = ok_in[i]
        rx, ry, rth, rv0, rv1 = ref[i, 0], ref[i, 1], ref[i, 2], rv[i, 0], rv[i, 1]
        if not run:
            rx, ry, rth, rv0, rv1 = 0.0, 0.0, 0.0, 0.0, 0.0
        elif not all_ok:
            run = (math.isfinite(rx) and math.isfinite(ry) and math.isfinite(rth)
                   and math.isfinite(rv0) and math.isfinite(rv1))
        ok[i] = run
        if ahead > 0.0:  # the target: the reference `ahead` s on (eq. 9, as unicycle_step)
            half = 0.5 * rv1 * ahead
            x = half / PI
            y = PI * (x if x != 0.0 else 1.0e-20)
            chord = rv0 * ahead * (math.sin(y) / y)
            mid = rth + half
            rx, ry, rth = rx + chord * math.cos(mid), ry + chord * math.sin(mid), \
                wrap(rth + rv1 * ahead)
        ex, ey = rx - yc[i, 0], ry - yc[i, 1]
        eth = wrap(rth - yc[i, 2])
        co, si = math.cos(yc[i, 2]), math.sin(yc[i, 2])
        ed = ex * co + ey * si
        err[i, 0], err[i, 1], err[i, 2], err[i, 3] = ex, ey, eth, ed
        e_lat = -si * ex + co * ey
        direction = -1.0 if rv0 < 0 else 1.0
        if lateral_fade > 0.0:
            direction = direction * _min(abs(rv0) / lateral_fade, 1.0)
        e_theta = wrap(eth + direction * math.atan(lateral_gain * e_lat))
        dv, dw = _infer_row(gain_theta * e_theta, gain_d * ed, w_theta, w_d, a_theta, a_d, cons,
                            c, w, method, v_half, w_half, mu, agg)
        if feedforward:
            v, om = rv0 * math.cos(eth) + dv, rv1 + dw
        else:
            v, om = dv, dw
        v = _min(_max(v, -max_speed), max_speed)
        if not run:
            v, om = 0.0, 0.0
        # the wheel limit, keeping the curvature (ControllerBase._limit, eqs. 5 and 3)
        wr = v / r + (L / (2.0 * r)) * om
        wl = v / r - (L / (2.0 * r)) * om
        peak = _max(abs(wl), abs(wr))
        if peak > max_wheel:
            scale = max_wheel / _max(peak, 1e-12)
            wl, wr = wl * scale, wr * scale
        out[i, 0] = 0.5 * r * (wr + wl)
        out[i, 1] = (r / L) * (wr - wl)
        out[i, 2], out[i, 3] = wl, wr
    return ok, out, err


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
