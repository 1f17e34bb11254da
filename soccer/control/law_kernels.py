"""The control law's compiled kernels (numba `@njit(cache=True)`; pure).

`fuzzy_kernel` is `soccer.control.fuzzy.FuzzyController.infer` (Table I, min-max Mamdani,
"mom" / "centroid" / "weighted" defuzzification on the unit universe), `validate` the row
checks of `soccer.control.step.ControllerBase.prepare`, `pfc_delay_command` the pfc-delay
target, error, law, speed limit and wheel limit of `soccer.control.controllers.PfcDelayCtl`
(`ControllerBase.command`), one robot at a time in the order of the numpy expressions; see
soccer/control/kernels.py for the conventions (`wrap`, NaN-propagating `_max` / `_min`) and
tests/control/test_kernels.py for the equality checks. V m/s, omega rad/s, angles rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from soccer.control.kernels import PI, _max, _min, wrap

TIE_TOL = 1e-9  # soccer.control.fuzzy.TIE_TOL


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
