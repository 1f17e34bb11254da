"""The common case of `ControlLoop.tick` as one or two compiled calls (numba; pure).

`soccer.control.loop.ControlLoop.tick` is a few dozen kernel calls glued by Python
(supervisor, reference lookups, validation, prediction, law, limits, command history,
tracking error); for the 1-32 robots of a field the glue, not the arithmetic, is most of
the tick, and it costs 2-4 times more after 16 ms asleep (docs/control.md, "Speed of the
loop step"). These kernels run the same kernels (soccer/control/kernels.py,
law_kernels.py, avoid_kernel.py) in the same order on the same values, so the results are
those of the step they replace, bit for bit:

- `tick_kernel`: the whole tick without avoidance: goal errors, the references' ends,
  `Supervisor.step`, then (when no slot replans or resets: `common`) the reference at
  t + T, `ControllerBase.prepare` (validation, the delay-aware prediction) and
  `PfcDelayCtl.command` on the running rows, the NaN guard, the command recorded in the
  `CommandHistory` and the tracking error;
- `prepare_kernel` (the same first half, plus what the avoider needs: where every robot is
  now, the carrots' tracking error, the nominal reference at t and its end at t + T) and
  `command_kernel` (the second half on the avoider's reference) around `Avoider.step`.

Every slot runs `pfc-delay` (`soccer.control.fast_tick` decides when this applies; anything
else takes the step in soccer/control/loop.py, which is also the statement these are
tested against, tests/control/test_fused.py). A tick that is not `common` returns after the
supervisor (its other outputs are empty) and the caller continues on that path.
`law` packs `PfcDelayCtl`'s scalars, `model` the command history's
(`CommandHistory.model`), `est` the predictor's (`FastTick` builds them). s, m, rad.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from soccer.control.avoid_kernel import history_kernel
from soccer.control.kernels import (
    TRACKING,
    delay_aware_kernel,
    goal_errors_kernel,
    record_step,
    ref_sample,
    rollout_kernel,
    supervise,
    tracking_error,
    zero_nonfinite,
)
from soccer.control.law_kernels import pfc_delay_command, validate

BLOCKED = 5  # soccer.control.supervisor.BLOCKED


@njit(cache=True)
def _decide(t, pose, t_capture, estop, goal, has_goal, new_goal, on_nominal, valid, t_end,  # type: ignore[no-untyped-def]
            prev, seen_prev, sv):
    """Goal errors, `RefBank.done` at t (and at the captures) and `Supervisor.step`:
    (state, replan, reset, reapproach, common); clears new_goal, updates seen_prev.
    sv: max pose age, goal tolerances (m, rad), release factor, re-approach distance."""
    n = pose.shape[0]
    done = np.empty(n, dtype=np.bool_)
    seen = np.empty(n, dtype=np.bool_)
    for i in range(n):
        done[i] = valid[i] and t >= t_end[i] and on_nominal[i]
        seen[i] = valid[i] and t_capture[i] >= t_end[i]
    dist, head = goal_errors_kernel(pose, goal)
    state, replan, reset, reap = supervise(t, t_capture, has_goal, new_goal, done, dist, head,
                                           estop, seen, True, prev, seen_prev, sv[0], sv[1],
                                           sv[2], sv[3], sv[4])
    new_goal[:] = False
    common = True
    for i in range(n):
        if replan[i] or reset[i]:
            common = False
    return state, replan, reset, reap, common


@njit(cache=True)
def _masked(run, all_run, a, fill):  # type: ignore[no-untyped-def]
    """np.where(run[:, None], a, fill) (a itself when every row runs)."""
    if all_run:
        return a
    out = np.empty_like(a)
    for i in range(a.shape[0]):
        for c in range(a.shape[1]):
            out[i, c] = a[i, c] if run[i] else fill
    return out


@njit(cache=True)
def _predict(t, run, all_run, pose, t_capture, ref_next, ref_vel, goal, target,  # type: ignore[no-untyped-def]
             ht, head, count, valid_from, fresh, wheels, cmd, odom, eT, known, last_tc, est,
             model):
    """`ControllerBase.prepare` of the running rows (others NaN): (ok, Y_c(k+1)); the
    delay-aware prediction (`DelayAwarePredictor.predict`, or `rollout` at gain 1)."""
    p = _masked(run, all_run, pose, np.nan)
    rn = _masked(run, all_run, ref_next, np.nan)
    rv = _masked(run, all_run, ref_vel, 0.0)
    ok, p0, tc0, _ = validate(t, p, t_capture, rn, rv, goal)
    n_sub, nit, acc, kv, kth = int(model[0]), model[1], model[2], model[3], model[4]
    if count == 0:
        y = p0.copy()
    elif est[0] >= 1.0 and est[1] >= 1.0:
        y = rollout_kernel(ht, head, count, valid_from, fresh, wheels, cmd, odom, p0, tc0,
                           target, n_sub, nit, acc, kv, kth)
    else:
        y = delay_aware_kernel(ht, head, count, valid_from, fresh, wheels, cmd, odom, eT,
                               known, last_tc, p0, tc0, target, ok, est[0], est[1], est[2],
                               est[3], n_sub, nit, acc, kv, kth)
    return ok, y


@njit(cache=True)
def _command(run, any_run, all_run, ok, y, ref, rv, law, a_theta, a_d, cons, cen):  # type: ignore[no-untyped-def]
    """`PfcDelayCtl.command` on the running rows and the loop's NaN guard: v, omega,
    left, right (N,), predicted, compensated (N, 3), error (N, 4); rows not run 0 / NaN."""
    n = run.shape[0]
    v, w, wl, wr = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    if not any_run:
        return v, w, wl, wr, np.full((n, 3), np.nan), np.full((n, 3), np.nan), \
            np.full((n, 4), np.nan)
    rn = _masked(run, all_run, ref, np.nan)
    rvm = _masked(run, all_run, rv, 0.0)
    all_ok = True
    for i in range(n):
        all_ok = all_ok and ok[i]
    ok2, out, err = pfc_delay_command(
        all_ok, ok, y, rn, rvm, law[0], law[1], law[2], law[3], law[4], law[5] != 0.0, law[6],
        law[7], law[8], law[9], law[10], law[11], a_theta, a_d, cons, cen, law[12],
        int(law[13]), law[14], law[15])
    ym, yc = y, y
    if not all_ok:  # (ym + nan, as there: a zero's sign follows numpy's addition)
        ym, yc = np.empty((n, 3)), np.empty((n, 3))
        for i in range(n):
            m = 0.0 if ok2[i] else np.nan
            for c in range(3):
                ym[i, c] = y[i, c] + m
                yc[i, c] = y[i, c] + m
            for c in range(4):
                err[i, c] = err[i, c] + m
    for i in range(n):
        v[i], w[i], wl[i], wr[i] = out[i, 0], out[i, 1], out[i, 2], out[i, 3]
    zero_nonfinite(v, w, wl, wr)  # never send NaN to a robot
    return v, w, wl, wr, ym, yc, err


@njit(cache=True)
def _record(t_rec, wl, wr, ht, head, count, valid_from, fresh, wheels, cmd, odom, model):  # type: ignore[no-untyped-def]
    """`CommandHistory.record(t_rec, (wl, wr))` but for head and count (the caller's)."""
    c = head
    if count:
        j = (head - 1) % ht.shape[0]
        record_step(wheels, cmd, odom, j, c, float(t_rec - ht[j]), fresh, int(model[0]),
                    model[1], model[2], model[3], model[4])
    else:
        wheels[:, c] = 0.0
        odom[:, c] = 0.0
    for i in range(fresh.shape[0]):
        if fresh[i]:
            valid_from[i] = t_rec
        fresh[i] = False
        cmd[i, c, 0], cmd[i, c, 1] = wl[i], wr[i]
    ht[c] = t_rec


@njit(cache=True)
def _run_rows(state):  # type: ignore[no-untyped-def]
    n = state.shape[0]
    run = np.empty(n, dtype=np.bool_)
    zero = np.empty(n, dtype=np.bool_)
    any_run, all_run = False, True
    for i in range(n):
        run[i] = state[i] == TRACKING
        zero[i] = not run[i]
        any_run = any_run or run[i]
        all_run = all_run and run[i]
    return run, zero, any_run, all_run


@njit(cache=True)
def _delay(t, t_capture):  # type: ignore[no-untyped-def]
    out = np.empty(t_capture.shape[0])
    for i in range(out.shape[0]):
        out[i] = t - t_capture[i]
    return out


@njit(cache=True)
def tick_kernel(t, T, target, t_rec, pose, t_capture, estop, goal, has_goal, new_goal,  # type: ignore[no-untyped-def]
                on_nominal, valid, t0, t_end, k, off, tpose, tvel, dt, prev, seen_prev, sv,
                ht, head, count, valid_from, fresh, wheels, cmd, odom, model, eT, known,
                last_tc, est, law, a_theta, a_d, cons, cen, seg_t0):
    """`ControlLoop.tick` without avoidance, every slot on `pfc-delay` (see the module doc):
    (state, replan, reset, reapproach, common, run, zero, v, omega, left, right, predicted,
    compensated, reference, error, tracking error, delay); t: the tick, T: the loop
    period, target: the prediction's time, t_rec: the command's actuation time."""
    n = pose.shape[0]
    state, replan, reset, reap, common = _decide(
        t, pose, t_capture, estop, goal, has_goal, new_goal, on_nominal, valid, t_end, prev,
        seen_prev, sv)
    e1, e3, e4 = np.empty(0), np.empty((0, 3)), np.empty((0, 4))
    if not common:
        return (state, replan, reset, reap, common, replan, replan, e1, e1, e1, e1, e3, e3, e3,
                e4, e1, e1)
    run, zero, any_run, all_run = _run_rows(state)
    ref_next, ref_vel = ref_sample(np.full(n, t + T), t0, dt, k, off, valid, tpose, tvel)
    ok, y = run, e3
    if any_run:
        ok, y = _predict(t, run, all_run, pose, t_capture, ref_next, ref_vel, goal, target, ht,
                         head, count, valid_from, fresh, wheels, cmd, odom, eT, known, last_tc,
                         est, model)
    v, w, wl, wr, ym, yc, err = _command(run, any_run, all_run, ok, y, ref_next, ref_vel, law,
                                         a_theta, a_d, cons, cen)
    _record(t_rec, wl, wr, ht, head, count, valid_from, fresh, wheels, cmd, odom, model)
    behind = tracking_error(t_capture, pose, seg_t0, T, t0, dt, k, off, valid, tpose)
    return (state, replan, reset, reap, common, run, zero, v, w, wl, wr, ym, yc, ref_next, err,
            behind, _delay(t, t_capture))


@njit(cache=True)
def _behind(t_capture, pose, seg_t0, T, a_ht, a_hxy):  # type: ignore[no-untyped-def]
    """The tracking error against the carrots at the capture times (`ControlLoop._avoid`)."""
    then = history_kernel(a_ht, a_hxy, t_capture)
    n = pose.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = np.hypot(then[i, 0] - pose[i, 0], then[i, 1] - pose[i, 1])
        if t_capture[i] < seg_t0[i] + T:
            out[i] = np.nan
    return out


@njit(cache=True)
def prepare_kernel(t, T, target, pose, t_capture, estop, goal, has_goal, new_goal,  # type: ignore[no-untyped-def]
                   on_nominal, valid, t0, t_end, k, off, tpose, tvel, dt, prev, seen_prev, sv,
                   ht, head, count, valid_from, fresh, wheels, cmd, odom, model, eT, known,
                   last_tc, est, seg_t0, a_ht, a_hxy):
    """`ControlLoop.tick` with avoidance up to `Avoider.step` (see the module doc): (state,
    replan, reset, reapproach, common, run, zero, ok, Y_c(k+1), estimate, now, reference at
    t + T, its (v, omega), reference at t, its end by t + T, tracking error, delay)."""
    n = pose.shape[0]
    state, replan, reset, reap, common = _decide(
        t, pose, t_capture, estop, goal, has_goal, new_goal, on_nominal, valid, t_end, prev,
        seen_prev, sv)
    e1, e2, e3 = np.empty(0), np.empty((0, 2)), np.empty((0, 3))
    if not common:
        return (state, replan, reset, reap, common, replan, replan, replan, e3, e3, e3, e3, e2,
                e3, replan, e1, e1)
    run, zero, any_run, all_run = _run_rows(state)
    now = pose
    if not all_run:  # where a robot not driven is: its delayed pose rolled forward
        n_sub, nit, acc, kv, kth = int(model[0]), model[1], model[2], model[3], model[4]
        now = pose.copy() if count == 0 else rollout_kernel(
            ht, head, count, valid_from, fresh, wheels, cmd, odom, pose, t_capture, t, n_sub,
            nit, acc, kv, kth)
    ref_next, ref_vel = ref_sample(np.full(n, t + T), t0, dt, k, off, valid, tpose, tvel)
    ok, y = run, e3
    estimate = np.full((n, 3), np.nan)
    if any_run:
        ok, y = _predict(t, run, all_run, pose, t_capture, ref_next, ref_vel, goal, target, ht,
                         head, count, valid_from, fresh, wheels, cmd, odom, eT, known, last_tc,
                         est, model)
        for i in range(n):
            if run[i]:
                estimate[i, 0], estimate[i, 1], estimate[i, 2] = y[i, 0], y[i, 1], y[i, 2]
    behind = _behind(t_capture, pose, seg_t0, T, a_ht, a_hxy)
    nom_now, _ = ref_sample(np.full(n, t), t0, dt, k, off, valid, tpose, tvel)
    done_next = np.empty(n, dtype=np.bool_)
    for i in range(n):
        done_next[i] = valid[i] and t + T >= t_end[i]
    return (state, replan, reset, reap, common, run, zero, ok, y, estimate, now, ref_next,
            ref_vel, nom_now, done_next, behind, _delay(t, t_capture))


@njit(cache=True)
def command_kernel(t_rec, run, ok, y, ref, rv, law, a_theta, a_d, cons, cen, ht, head, count,  # type: ignore[no-untyped-def]
                   valid_from, fresh, wheels, cmd, odom, model, state, blocked):
    """The second half with avoidance: the command on the avoider's reference (ref, rv),
    the NaN guard, the command recorded, and `blocked` running rows marked in state (the
    decision's copy): (v, omega, left, right, predicted, compensated, error)."""
    n = run.shape[0]
    any_run, all_run = False, True
    for i in range(n):
        any_run = any_run or run[i]
        all_run = all_run and run[i]
    v, w, wl, wr, ym, yc, err = _command(run, any_run, all_run, ok, y, ref, rv, law, a_theta,
                                         a_d, cons, cen)
    _record(t_rec, wl, wr, ht, head, count, valid_from, fresh, wheels, cmd, odom, model)
    for i in range(n):
        if run[i] and blocked[i]:
            state[i] = BLOCKED
    return v, w, wl, wr, ym, yc, err
