"""`soccer.control.avoid.Avoider.step` in numpy: the statement the compiled step keeps.

`Avoider.step` runs compiled kernels (soccer/control/avoid_step_kernel.py,
avoid_kernel.py, orca_kernel.py); these functions are the numpy expressions they
replace, taking the `Avoider` whose state they read and update the same way
(`step_numpy(av, ...)` is `av.step(...)`). tests/control/test_kernels.py checks the two
equal tick by tick; nothing else calls them. m, s, m/s, rad.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from soccer.control.guards import error_peak, leash
from soccer.control.orca import (
    orca_lines_numpy,
    pair_gaps,
    rot,
    sample_velocity,
    solve_lines_numpy,
)
from soccer.kernel.field import FIELD
from soccer.kernel.kinematics import wrap_angle

if TYPE_CHECKING:
    from soccer.control.avoid import Avoider, AvoidResult

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def history_at_numpy(av: Avoider, t: FloatArray) -> FloatArray:
    """`Avoider.history_at` in numpy."""
    order = np.argsort(av._ht)
    ht, hxy = av._ht[order], av._hxy[order]
    t = np.asarray(t, dtype=float)
    out = np.full((av.n, 2), np.nan)
    ok = np.isfinite(t) & (t >= ht[np.isfinite(ht)].min(initial=np.inf))
    if not ok.any():
        return out
    k = np.clip(np.searchsorted(ht, t, side="right") - 1, 0, len(ht) - 2)
    t0, t1 = ht[k], ht[k + 1]
    with np.errstate(invalid="ignore"):
        f = np.where(np.isfinite(t0) & np.isfinite(t1) & (t1 > t0),
                     (t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
    f = np.clip(f, 0.0, 1.0)[:, None]
    rows = np.arange(av.n)
    val = hxy[k, rows] + f * (hxy[k + 1, rows] - hxy[k, rows])
    out[ok] = val[ok]
    return out


def neighbours_numpy(
    av: Avoider, run: BoolArray, others_xy: FloatArray, others_vel: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray, FloatArray]:
    """Nearest K neighbours of every robot: rel_p, vel_j, radius, share, valid, min gap."""
    p, n = av.p, av.n
    vel = av.speed[:, None] * np.stack([np.cos(av.heading), np.sin(av.heading)], -1)
    vel = np.where(run[:, None], vel, 0.0)
    pos = np.concatenate([av.xy, others_xy])
    allv = np.concatenate([vel, others_vel])
    m = pos.shape[0]
    own = np.arange(m) < n
    d = pos[None, :, :] - av.xy[:, None, :]  # (n, m, 2)
    dist = np.hypot(d[..., 0], d[..., 1])
    dist = np.where(np.isfinite(dist), dist, np.inf)
    dist[np.arange(n), np.arange(n)] = np.inf
    dist[:, :n][av.world[:, None] != av.world[None, :]] = np.inf
    min_gap = dist.min(axis=1) if m else np.full(n, np.inf)
    k = min(p.neighbours, m)
    idx = np.argsort(dist, axis=1)[:, :k] if m else np.zeros((n, 0), dtype=int)
    dk = np.take_along_axis(dist, idx, axis=1)
    valid = dk <= p.sense_m
    rel = np.take_along_axis(d, idx[..., None], axis=1)
    vj = allv[idx]
    is_own = own[idx]
    moving_own = is_own & run[np.minimum(idx, n - 1)]
    extra = np.concatenate([np.full(n, p.margin_m) + av.excess, av._omargin + av._ox])
    radius = 2 * p.radius_m + extra[idx] + av.excess[:, None]
    oshare = np.concatenate([np.ones(n), av._oshare])[idx]
    share = np.where(moving_own, 0.5, np.where(is_own, 1.0, oshare))
    rel = np.where(valid[..., None], rel, 0.0)
    return rel, np.where(valid[..., None], vj, 0.0), radius, share, valid, min_gap


def choose_numpy(av: Avoider, v_pref: FloatArray, vel_i: FloatArray, run: BoolArray,
                 others_xy: FloatArray, others_vel: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(velocity (N, 2), min gap (N,)) from the method."""
    p = av.p
    rel, vj, radius, share, valid, gap = neighbours_numpy(av, run, others_xy, others_vel)
    if p.method == "sample":
        return sample_velocity(v_pref, vel_i, rel, vj, radius, share, valid,
                               p.catchup_speed, p.horizon_s), gap
    point, nrm = orca_lines_numpy(rel, vel_i[:, None, :] - vj, vel_i[:, None, :], radius,
                                  share, p.horizon_s, av.T)
    v, _ = solve_lines_numpy(v_pref, point, nrm, valid, p.catchup_speed)
    hit = np.hypot(*(v - v_pref).T) > 1e-9
    if hit.any():  # everybody keeps right: symmetric conflicts do not stall
        v2, _ = solve_lines_numpy(rot(v_pref, -p.bias_rad), point, nrm, valid, p.catchup_speed)
        v = np.where(hit[:, None], v2, v)
    return v, gap


def occupied_numpy(
    av: Avoider, goal: FloatArray, done: BoolArray, others_xy: FloatArray
) -> tuple[BoolArray, FloatArray]:
    p, n = av.p, av.n
    pos = np.concatenate([av.xy, others_xy])
    reach = 2 * p.radius_m + np.concatenate(
        [np.full(n, p.margin_m), av._omargin])
    d = goal[:, None, :2] - pos[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    dist[np.arange(n), np.arange(n)] = np.inf
    dist[:, :n][av.world[:, None] != av.world[None, :]] = np.inf
    dist = np.where(np.isfinite(dist), dist, np.inf)
    j = np.argmin(dist, axis=1) if pos.shape[0] else np.zeros(n, dtype=int)
    rows = np.arange(n)
    blocked = done & (dist[rows, j] < reach[j]) if pos.shape[0] else np.zeros(n, bool)
    away = av.xy - pos[j]
    al = np.hypot(away[:, 0], away[:, 1])
    unit = away / np.where(al > 1e-9, al, 1.0)[:, None]
    target = pos[j] + unit * (reach[j] + 0.01)[:, None]
    return blocked, np.where(blocked[:, None], target, goal[:, :2])


def brake_numpy(
    av: Avoider, xy_next: FloatArray, speed_next: FloatArray, run: BoolArray,
    others_next: FloatArray,
) -> tuple[BoolArray, BoolArray]:
    """The last safety net under the velocity choice, which a unicycle cannot always
    follow: (stop, slow). `stop`: moving on would bring the carrot inside half the
    margin of a neighbour and closer than now (it stays where it is). `slow`: it would
    come within its braking distance at `brake_accel` of that (it decelerates)."""
    p, n = av.p, av.n
    x = av.excess
    lim_own = 2 * p.radius_m + 0.5 * p.margin_m + x[:, None] + x[None, :]
    lim_oth = 2 * p.radius_m + 0.5 * av._omargin[None, :] + x[:, None] + av._ox[None, :]
    reach = (speed_next**2 / (2.0 * p.brake_accel))[:, None]
    stop = np.zeros(n, dtype=bool)
    other_world = av.world[:, None] != av.world[None, :]
    old = pair_gaps(av.xy, av.xy)
    old_o = pair_gaps(av.xy, others_next)
    slow = np.zeros(n, dtype=bool)
    for _ in range(3):
        nxt = np.where(stop[:, None] | ~run[:, None], av.xy, xy_next)
        new = pair_gaps(nxt, nxt)
        new[other_world] = np.inf
        new_o = pair_gaps(nxt, others_next)
        closing, closing_o = new < old - 1e-9, new_o < old_o - 1e-9
        bad = closing & (new < lim_own)
        bad_o = closing_o & (new_o < lim_oth)
        slow = run & (((new < lim_own + reach) & closing).any(axis=1)
                      | ((new_o < lim_oth + reach) & closing_o).any(axis=1))
        more = run & ~stop & (bad.any(axis=1) | bad_o.any(axis=1))
        if not more.any():
            break
        stop |= more
    return stop, slow & ~stop


def unicycle_numpy(
    av: Avoider, v: FloatArray, nom_next: FloatArray, constrained: BoolArray, hold: BoolArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    p, T = av.p, av.T
    spd = np.hypot(v[:, 0], v[:, 1])
    h_want = np.where(spd > 0.02, np.arctan2(v[:, 1], v[:, 0]),
                      np.where(constrained | hold, av.heading, nom_next[:, 2]))
    dh = np.clip(wrap_angle(h_want - av.heading), -p.max_turn * T, p.max_turn * T)
    h_new = wrap_angle(av.heading + dh)
    s_tgt = spd * np.maximum(0.0, np.cos(wrap_angle(h_want - h_new)))
    s_new = np.clip(s_tgt, av.speed - p.max_accel * T, av.speed + p.max_accel * T)
    s_new = np.clip(s_new, 0.0, p.catchup_speed)
    h_mid = av.heading + 0.5 * dh
    ds = 0.5 * (av.speed + s_new) * T
    step = ds[:, None] * np.stack([np.cos(h_mid), np.sin(h_mid)], -1)
    return FIELD.clamp(av.xy + step, p.radius_m), h_new, s_new, dh


def step_numpy(
    av: Avoider, t: float, nom_now: FloatArray, nom_next: FloatArray, nom_vel: FloatArray,
    run: BoolArray, pose: FloatArray, goal: FloatArray, nominal_done: BoolArray,
    others_xy: FloatArray | None = None, others_vel: FloatArray | None = None,
    world: NDArray[np.int64] | None = None, others_span: FloatArray | None = None,
    others_peer: BoolArray | None = None, others_moving: BoolArray | None = None,
    estimate: FloatArray | None = None, behind: FloatArray | None = None,
    others_excess: FloatArray | None = None,
) -> AvoidResult:
    """`Avoider.step` in numpy (its docstring says what each argument is)."""
    if world is not None:
        av.world = np.asarray(world, dtype=np.int64).reshape(av.n)
    p, T = av.p, av.T
    run = np.asarray(run, dtype=bool)
    oxy = np.zeros((0, 2)) if others_xy is None else np.asarray(others_xy, float).reshape(-1, 2)
    ovel = np.zeros_like(oxy) if others_vel is None else np.asarray(others_vel, float)
    span = (np.zeros(oxy.shape[0]) if others_span is None
            else np.asarray(others_span, float).reshape(-1))
    peer = (np.zeros(oxy.shape[0], dtype=bool) if others_peer is None
            else np.asarray(others_peer, dtype=bool).reshape(-1))
    moving = (np.zeros_like(peer) if others_moving is None
              else np.asarray(others_moving, dtype=bool).reshape(-1) & peer)
    pad = p.other_uncertainty * np.hypot(ovel[:, 0], ovel[:, 1]) * span
    # per other: what is added to two radii (margin) and the share of avoidance taken
    av._omargin = np.where(peer, p.margin_m, p.other_margin_m + pad)
    av._oshare = np.where(moving, 0.5, np.where(peer, 1.0, p.other_share))
    av._ox = (np.zeros(oxy.shape[0]) if others_excess is None
                else np.nan_to_num(np.asarray(others_excess, float).reshape(-1)))
    av.error, av.excess = error_peak(av.error, behind, run, p.error_decay * T,
                                         0.5 * p.margin_m)
    rest = ~run
    av.xy[rest] = pose[rest, :2]
    av.heading[rest] = np.nan_to_num(pose[rest, 2])
    av.speed[rest] = 0.0
    av.on_nominal[rest] = True
    vel_i = av.speed[:, None] * np.stack([np.cos(av.heading), np.sin(av.heading)], -1)
    p0, p1 = nom_now[:, :2], nom_next[:, :2]
    done = np.asarray(nominal_done, dtype=bool) & run
    blocked, target = occupied_numpy(av, goal, done, oxy)
    p0 = np.where(blocked[:, None], target, p0)
    p1 = np.where(blocked[:, None], target, p1)
    off = np.where(run[:, None], p0 - av.xy, 0.0)
    v_pref = np.where(run[:, None], (p1 - p0) / T + off / p.rejoin_s, 0.0)
    sp = np.hypot(v_pref[:, 0], v_pref[:, 1])
    v_pref *= np.minimum(1.0, p.catchup_speed / np.maximum(sp, 1e-12))[:, None]
    v_pref = np.nan_to_num(v_pref)
    if p.method == "none":
        v, gap = v_pref, neighbours_numpy(av, run, oxy, ovel)[5]
    else:
        v, gap = choose_numpy(av, v_pref, vel_i, run, oxy, ovel)
    constrained = run & (np.hypot(*(v - v_pref).T) > 1e-9)
    gap_nom = np.hypot(*off.T)
    close = (gap_nom < 2e-3) & (np.abs(wrap_angle(nom_now[:, 2] - av.heading)) < 0.05)
    # at rest by the goal: onto it, then turn on the spot to the goal heading
    snap = done & (gap_nom < 0.01) & ~constrained & ~blocked
    close |= snap & (np.abs(wrap_angle(nom_next[:, 2] - av.heading)) < 0.05)
    passing = run & ~constrained & ~blocked & (av.on_nominal | close)
    ref_next = np.array(nom_next, dtype=float, copy=True)
    ref_vel = np.array(nom_vel, dtype=float, copy=True)
    xy_new, h_new, s_new, dh = unicycle_numpy(av, v, nom_next, constrained, blocked)
    xy_next = np.where(passing[:, None], p1, xy_new)
    passing_was = passing.copy()
    stop = slow = np.zeros(av.n, dtype=bool)
    if p.method != "none":
        s_next = np.where(passing, nom_vel[:, 0], s_new)
        stop, slow = brake_numpy(av, xy_next, s_next, run, oxy + ovel * T)
    # only with another robot within sensing range: alone, a carrot needs no margin kept
    # (and the paper's single-robot runs keep their reference, docs/control.md)
    wait, leash_f = leash(av.xy, xy_next, run & ~stop & (gap <= p.sense_m), estimate,
                          behind, p.leash_m)
    passing &= ~(stop | slow | wait)
    if slow.any():  # decelerate along the new heading
        s_slow = np.maximum(av.speed - p.brake_accel * T, 0.0)
        s_new[slow] = np.minimum(s_new[slow], s_slow[slow])
        ds = 0.5 * (av.speed[slow] + s_new[slow]) * T
        hm = av.heading[slow] + 0.5 * dh[slow]
        xy_new[slow] = av.xy[slow] + ds[:, None] * np.stack([np.cos(hm), np.sin(hm)], -1)
    s_new[stop], xy_new[stop] = 0.0, av.xy[stop]
    if wait.any():  # along its heading, slower, at the leash's factor
        f = leash_f[wait]
        s_new[wait] = f * np.minimum(s_new[wait], np.where(
            passing_was[wait], nom_vel[wait, 0], s_new[wait]))
        hw = h_new[wait]
        xy_new[wait] = av.xy[wait] + (s_new[wait] * T)[:, None] * np.stack(
            [np.cos(hw), np.sin(hw)], -1)
    shaped = run & ~passing
    turn = shaped & snap & ~stop
    if turn.any():
        xy_new[turn], s_new[turn] = p1[turn], 0.0
        dh[turn] = np.clip(wrap_angle(nom_next[turn, 2] - av.heading[turn]),
                           -p.max_turn * T, p.max_turn * T)
        h_new[turn] = wrap_angle(av.heading[turn] + dh[turn])
    ref_next[shaped, :2] = xy_new[shaped]
    ref_next[shaped, 2] = h_new[shaped]
    ref_vel[shaped, 0] = s_new[shaped]
    ref_vel[shaped, 1] = dh[shaped] / T
    av.xy[passing] = p1[passing]
    av.heading[passing] = nom_next[passing, 2]
    av.speed[passing] = nom_vel[passing, 0]
    av.xy[shaped] = xy_new[shaped]
    av.heading[shaped] = h_new[shaped]
    av.speed[shaped] = s_new[shaped]
    av.on_nominal = passing | rest
    j = av._head
    av._ht[j] = t + T
    # the reference of each robot at t + T (a robot at rest: its nominal, e.g. the goal)
    av._hxy[j] = np.where(rest[:, None] & np.isfinite(p1), p1, av.xy)
    av._head = (j + 1) % len(av._ht)
    from soccer.control.avoid import AvoidResult

    return AvoidResult(ref_next=ref_next, ref_vel=ref_vel, active=shaped,
                       constrained=constrained, blocked=blocked, min_gap_m=gap, v_cmd=v,
                       waiting=wait)

