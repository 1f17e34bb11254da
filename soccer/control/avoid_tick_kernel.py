"""The common tick with avoidance (`orca` or `none`) as two compiled calls (numba; pure).

`soccer.control.tick_kernel.prepare_kernel` + `command_kernel` leave `Avoider.step`
(soccer/control/avoid.py) between them, with its own Python glue around its kernels. Here
it is inside them, in its order, on the same values (soccer/control/fast_tick.py):

- `open_kernel`: `prepare_kernel`, then the avoider's `prologue_kernel` (margins, shares,
  error peaks, carrots at rest, preferred velocities, every centre distance);
- numpy's `argsort` of those distances, in between, as in `Avoider.step` (its order of
  equal distances decides the neighbours: docs/control.md, "The avoider compiled");
- `close_kernel`: `gather_kernel` and the ORCA choice (`orca_kernel.choose_kernel`; none:
  the preferred velocity), `finish_kernel` (carrot step, brake, leash, history), then
  `command_kernel`'s command, NaN guard, history record and `blocked` state.

`pro`, `orca` and `fin` are `Avoider`'s scalar tuples (`_pro`, `_orca`, `_fin`) as arrays
(fin[0]: the brake on, 1/0). m, s, rad.
"""

from __future__ import annotations

import numpy as np
from numba import njit, objmode

from soccer.control.avoid_step_kernel import finish_kernel, gather_kernel, prologue_kernel
from soccer.control.orca_kernel import choose_kernel
from soccer.control.tick_kernel import command_kernel, prepare_kernel


@njit(cache=True)
def open_kernel(t, T, target, pose, t_capture, estop, goal, has_goal, new_goal, on_nominal,  # type: ignore[no-untyped-def]
                valid, t0, t_end, k, off, tpose, tvel, dt, prev, seen_prev, sv, ht, head,
                count, valid_from, fresh, wheels, cmd, odom, model, eT, known, last_tc, est,
                seg_t0, a_ht, a_hxy, oxy, ovel, span, peer, moving, oexcess, xy, heading,
                speed, error, world, pro):
    """`prepare_kernel`'s outputs, then (when `common`) the prologue's: (excess, omargin,
    oshare, ox, vel_i, blocked, p1, off, v_pref, dist, gap); empty when not common."""
    out = prepare_kernel(t, T, target, pose, t_capture, estop, goal, has_goal, new_goal,
                         on_nominal, valid, t0, t_end, k, off, tpose, tvel, dt, prev,
                         seen_prev, sv, ht, head, count, valid_from, fresh, wheels, cmd, odom,
                         model, eT, known, last_tc, est, seg_t0, a_ht, a_hxy)
    e1, e2 = np.empty(0), np.empty((0, 2))
    if not out[4]:
        return out, (e1, e1, e1, e1, e2, out[1], e2, e2, e2, e2, e1)
    run, now, ref_next, nom_now, done_next, behind = out[5], out[10], out[11], out[13], \
        out[14], out[15]
    return out, prologue_kernel(
        run, now, nom_now, ref_next, goal, done_next, oxy, ovel, span, peer, moving, oexcess,
        behind, True, xy, heading, speed, on_nominal, error, world, pro[0], pro[1], pro[2],
        pro[3], pro[4], pro[5], pro[6], pro[7], pro[8])


@njit(cache=True)
def close_kernel(t, t_rec, orca_on, idx, dist, run, ok, y, nom_now, nom_next, nom_vel, p1,  # type: ignore[no-untyped-def]
                 off, blocked, done, gap, est, behind, oxy, ovel, world, excess, omargin, ox,
                 oshare, vel_i, v_pref, xy, heading, speed, on_nominal, a_ht, a_hxy, a_head,
                 fin, orca, law, a_theta, a_d, cons, cen, ht, head, count, valid_from, fresh,
                 wheels, cmd, odom, model, state):
    """The velocity choice, `finish_kernel` and `command_kernel`: ((ref_next, ref_vel,
    shaped, constrained, waiting, v_cmd), (v, omega, left, right, predicted, compensated,
    error)); updates the carrots, their history row a_head and the command history."""
    v = v_pref
    if orca_on:
        rel, vj, radius, share, valid = gather_kernel(
            idx, dist, xy, oxy, vel_i, ovel, run, excess, omargin, ox, oshare, fin[2], fin[3],
            fin[8])
        v = choose_kernel(v_pref, vel_i, rel, vj, radius, share, valid, orca[0], orca[1],
                          orca[2], orca[3], orca[4])
    ref_next, ref_vel, shaped, constrained, wait = finish_kernel(
        t, v, v_pref, run, nom_now, nom_next, nom_vel, p1, off, blocked, done, gap, est, True,
        behind, True, oxy, ovel, world, excess, omargin, ox, xy, heading, speed, on_nominal,
        a_ht, a_hxy, a_head, fin[0] != 0.0, fin[1], fin[2], fin[3], fin[4], fin[5], fin[6],
        fin[7], fin[8], fin[9], fin[10], fin[11], fin[12], fin[13])
    cmds = command_kernel(t_rec, run, ok, y, ref_next, ref_vel, law, a_theta, a_d, cons, cen,
                          ht, head, count, valid_from, fresh, wheels, cmd, odom, model, state,
                          blocked)
    return (ref_next, ref_vel, shaped, constrained, wait, v), cmds


@njit(cache=True)
def avoid_tick_kernel(t, T, target, pose, t_capture, estop, goal, has_goal, new_goal,  # type: ignore[no-untyped-def]
                      on_nominal, valid, t0, t_end, k, off, tpose, tvel, dt, prev, seen_prev,
                      sv, ht, head, count, valid_from, fresh, wheels, cmd, odom, model, eT,
                      known, last_tc, est, seg_t0, a_ht, a_hxy, oxy, ovel, span, peer, moving,
                      oexcess, xy, heading, speed, error, world, pro, orca_on, k_nb, t_rec,
                      a_head, fin, orca, law, a_theta, a_d, cons, cen):
    """`open_kernel`, numpy's argsort (in object mode: numpy's own order of equal
    distances), `close_kernel`, in one call: ((state, the decision's state, replan, reset,
    reapproach, common, run, zero, tracking error, delay), (excess, omargin, oshare, ox,
    blocked, gap), `close_kernel`'s two tuples); the last two empty when not common."""
    out, pro_out = open_kernel(
        t, T, target, pose, t_capture, estop, goal, has_goal, new_goal, on_nominal, valid, t0,
        t_end, k, off, tpose, tvel, dt, prev, seen_prev, sv, ht, head, count, valid_from,
        fresh, wheels, cmd, odom, model, eT, known, last_tc, est, seg_t0, a_ht, a_hxy, oxy,
        ovel, span, peer, moving, oexcess, xy, heading, speed, error, world, pro)
    (state, replan, reset, reap, common, run, zero, ok, y, estimate, _, ref_next, ref_vel,
     nom_now, done_next, behind, delay) = out
    excess, omargin, oshare, ox, vel_i, blocked, p1, offs, v_pref, dist, gap = pro_out
    dstate = state.copy()  # the decision's (blocked rows marked in it)
    head_out = (state, dstate, replan, reset, reap, common, run, zero, behind, delay)
    av_out = (excess, omargin, oshare, ox, blocked, gap)
    if not common:
        e1, e2, e3 = np.empty(0), np.empty((0, 2)), np.empty((0, 3))
        return head_out, av_out, (e3, e2, replan, replan, replan, e2), \
            (e1, e1, e1, e1, e3, e3, np.empty((0, 4)))
    idx = np.zeros((0, 0), dtype=np.int64)
    if orca_on:
        with objmode(idx="int64[:, ::1]"):
            idx = np.argsort(dist, axis=1)[:, :k_nb].copy()
    shaped, cmds = close_kernel(
        t, t_rec, orca_on, idx, dist, run, ok, y, nom_now, ref_next, ref_vel, p1, offs,
        blocked, done_next, gap, estimate, behind, oxy, ovel, world, excess, omargin, ox,
        oshare, vel_i, v_pref, xy, heading, speed, on_nominal, a_ht, a_hxy, a_head, fin, orca,
        law, a_theta, a_d, cons, cen, ht, head, count, valid_from, fresh, wheels, cmd, odom,
        model, dstate)
    return head_out, av_out, shaped, cmds
