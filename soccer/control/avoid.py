"""Avoidance: shape every robot's reference around the other robots (pure, vectorised).

The tracking controllers keep tracking a reference; this module moves that reference.
Each robot of the instance has a *carrot*: a unicycle (position, heading, speed) that is
the reference the controller tracks. While nothing is in the way the carrot IS the
nominal reference of `soccer.control.reference` (same numbers, bit for bit). Every tick:

1. preferred velocity v_pref: the nominal reference's motion over the period plus a pull
   back onto it (`rejoin_s`), capped at `catchup_speed`;
2. a collision-free velocity near v_pref (the method):
   - ``orca``: Optimal Reciprocal Collision Avoidance (van den Berg, Guy, Lin, Manocha,
     "Reciprocal n-body collision avoidance", 2011): one half-plane per neighbour in
     velocity space, each robot of this instance taking half of the avoidance, and the
     velocity closest to v_pref in their intersection. The 2-D programme is solved
     exactly by enumerating its candidate optima (v_pref, projections onto each line,
     pairwise line intersections, line/speed-circle intersections), vectorised over
     robots; an infeasible one takes the least-violating candidate. The robots are
     differential drive: as in ORCA-DD (Snape, van den Berg, Guy, Manocha, IROS 2010)
     the disks are enlarged by the tracking error (`margin_m`);
   - ``sample``: a sampling planner in the manner of TIGERs' Sumatra trajectory path
     finder and ER-Force's planner: candidate velocities (directions x speeds) rolled
     out over `horizon_s` against every neighbour's constant-velocity prediction, scored
     by deviation from v_pref plus a penalty for an early first collision;
   - ``none``: the nominal reference.
3. the carrot follows that velocity as a unicycle (heading rate <= `max_turn`, speed
   change <= `max_accel`, no reversing), so the controllers get a feasible reference.

Symmetric conflicts (head-on, mirror swaps) would stall ORCA (the relative velocity lies
on the line of centres); every constrained robot therefore rotates v_pref clockwise by
`bias_rad` (everybody keeps right), which turns swaps into roundabouts. A robot whose
nominal reference has ended but whose carrot is held off the goal by a neighbour is
`blocked`. Neighbours: the carrots of this instance's robots (their planned motion) and
`others`, positions and velocities of every other robot seen, already extrapolated to
now by the caller (`soccer.control.others`). Units: m, s, rad; time is passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid_kernel import history_kernel, occupied_kernel, unicycle_kernel
from soccer.control.guards import error_peak, leash
from soccer.control.orca import orca_lines, pair_gaps, rot, sample_velocity, solve_lines
from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.kinematics import wrap_angle

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
AVOID_METHODS = ("none", "orca", "sample")


@dataclass(frozen=True)
class AvoidParams:
    method: str = "orca"
    radius_m: float = ROBOT_RADIUS_M
    margin_m: float = 0.05
    """Added to 2 radius_m between two carrots of this instance (their tracking error), m."""
    other_margin_m: float = 0.05
    """Added to 2 radius_m against a robot known only from (extrapolated) poses, m."""
    horizon_s: float = 1.0
    """ORCA time horizon tau / sampling rollout, s."""
    sense_m: float = 1.5
    """Neighbours further than this are ignored, m."""
    neighbours: int = 8
    """At most this many nearest neighbours per robot."""
    max_speed: float = 0.8
    catchup_speed: float = 1.0
    max_accel: float = 1.5
    max_turn: float = 4.0
    """Carrot heading rate limit, rad/s."""
    rejoin_s: float = 0.4
    bias_rad: float = 0.35
    brake_accel: float = 2.0
    """Deceleration of a carrot that would come within its braking distance of the
    margin, m/s^2 (the robot can follow: its limit is about 3, docs/architecture.md)."""
    other_uncertainty: float = 0.3
    """A robot known from poses is enlarged by this fraction of the distance its pose was
    extrapolated (speed x (now - t_capture)): its velocity may have changed meanwhile."""
    other_share: float = 1.0
    """Share of the avoidance a robot takes against an `others` robot (1: all of it)."""
    leash_m: float = 0.06
    """A carrot further than this ahead of its robot (the controllers' predicted pose at
    t + T), with another robot within `sense_m`, slows down, and stands at twice it: the
    carrot waits for a robot that fell behind (a starved simulator or radio, a push), so the
    margins between carrots stay margins between robots (ORCA-DD's bounded tracking error),
    m. 0: off."""
    error_decay: float = 0.1
    """The observed tracking error of a robot (`behind`) is remembered as a peak that
    decays at this rate, m/s; the part of it over half `margin_m` enlarges the robot's disk
    (ORCA-DD: disks enlarged by the tracking error; it is that error, measured)."""
    goal_tol_m: float = 0.03
    history_s: float = 2.5
    """How far back the carrot positions are kept (tracking error at t_capture), s."""

    def __post_init__(self) -> None:
        if self.method not in AVOID_METHODS:
            raise ValueError(f"unknown avoidance {self.method!r}; one of {AVOID_METHODS}")
        if self.horizon_s <= 0 or self.neighbours < 1 or self.max_speed <= 0:
            raise ValueError("need horizon_s > 0, neighbours >= 1, max_speed > 0")


@dataclass
class AvoidResult:
    ref_next: FloatArray
    """(N, 3) reference pose for t + T."""
    ref_vel: FloatArray
    """(N, 2) reference (v m/s, omega rad/s)."""
    active: BoolArray
    """The carrot is off the nominal reference (avoiding or rejoining)."""
    constrained: BoolArray
    """A neighbour changed the velocity this tick."""
    blocked: BoolArray
    min_gap_m: FloatArray
    """Closest centre distance to any neighbour (carrots/others), m."""
    v_cmd: FloatArray
    """(N, 2) the chosen velocity (m/s, field frame)."""
    waiting: BoolArray | None = None
    """The carrot was held back for its robot (`leash_m`) this tick."""


class Avoider:
    """The carrots of N robots (slots of a ControlLoop) and their recent positions."""

    def __init__(self, n: int, period_s: float, params: AvoidParams | None = None) -> None:
        self.p = params or AvoidParams()
        self.n, self.T = n, float(period_s)
        self.xy = np.full((n, 2), np.nan)
        self.heading = np.zeros(n)
        self.speed = np.zeros(n)
        self.on_nominal = np.ones(n, dtype=bool)
        h = int(math.ceil(self.p.history_s / self.T)) + 2
        self._ht = np.full(h, -np.inf)
        self._hxy = np.full((h, n, 2), np.nan)
        self._head = 0
        self.world = np.zeros(n, dtype=np.int64)
        self._omargin = np.zeros(0)
        self._ox = np.zeros(0)
        self.error = np.zeros(n)
        """(N,) the decaying peak of each robot's measured tracking error, m."""
        self.excess = np.zeros(n)
        """(N,) how much each robot's disk is enlarged (error over half the margin), m."""
        self._oshare = np.zeros(0)

    def reset(self, mask: BoolArray, pose: FloatArray) -> None:
        """Carrots of `mask` restart at `pose` (N, 3) at rest (a fresh nominal starts there)."""
        m = np.asarray(mask, dtype=bool)
        self.xy[m] = pose[m, :2]
        self.heading[m] = pose[m, 2]
        self.speed[m] = 0.0
        self.on_nominal[m] = True

    def history_at(self, t: FloatArray) -> FloatArray:
        """Carrot positions (N, 2) at times t (N,) by linear interpolation (NaN: unknown);
        compiled (soccer/control/avoid_kernel.py), the same as `history_at_numpy`."""
        return history_kernel(self._ht, self._hxy,  # type: ignore[no-any-return]
                              np.ascontiguousarray(t, dtype=float).reshape(self.n))

    def history_at_numpy(self, t: FloatArray) -> FloatArray:
        """`history_at` in numpy (the reference)."""
        order = np.argsort(self._ht)
        ht, hxy = self._ht[order], self._hxy[order]
        t = np.asarray(t, dtype=float)
        out = np.full((self.n, 2), np.nan)
        ok = np.isfinite(t) & (t >= ht[np.isfinite(ht)].min(initial=np.inf))
        if not ok.any():
            return out
        k = np.clip(np.searchsorted(ht, t, side="right") - 1, 0, len(ht) - 2)
        t0, t1 = ht[k], ht[k + 1]
        with np.errstate(invalid="ignore"):
            f = np.where(np.isfinite(t0) & np.isfinite(t1) & (t1 > t0),
                         (t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
        f = np.clip(f, 0.0, 1.0)[:, None]
        rows = np.arange(self.n)
        val = hxy[k, rows] + f * (hxy[k + 1, rows] - hxy[k, rows])
        out[ok] = val[ok]
        return out

    def _neighbours(
        self, run: BoolArray, others_xy: FloatArray, others_vel: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray, FloatArray]:
        """Nearest K neighbours of every robot: rel_p, vel_j, radius, share, valid, min gap."""
        p, n = self.p, self.n
        vel = self.speed[:, None] * np.stack([np.cos(self.heading), np.sin(self.heading)], -1)
        vel = np.where(run[:, None], vel, 0.0)
        pos = np.concatenate([self.xy, others_xy])
        allv = np.concatenate([vel, others_vel])
        m = pos.shape[0]
        own = np.arange(m) < n
        d = pos[None, :, :] - self.xy[:, None, :]  # (n, m, 2)
        dist = np.hypot(d[..., 0], d[..., 1])
        dist = np.where(np.isfinite(dist), dist, np.inf)
        dist[np.arange(n), np.arange(n)] = np.inf
        dist[:, :n][self.world[:, None] != self.world[None, :]] = np.inf
        min_gap = dist.min(axis=1) if m else np.full(n, np.inf)
        k = min(p.neighbours, m)
        idx = np.argsort(dist, axis=1)[:, :k] if m else np.zeros((n, 0), dtype=int)
        dk = np.take_along_axis(dist, idx, axis=1)
        valid = dk <= p.sense_m
        rel = np.take_along_axis(d, idx[..., None], axis=1)
        vj = allv[idx]
        is_own = own[idx]
        moving_own = is_own & run[np.minimum(idx, n - 1)]
        extra = np.concatenate([np.full(n, p.margin_m) + self.excess, self._omargin + self._ox])
        radius = 2 * p.radius_m + extra[idx] + self.excess[:, None]
        oshare = np.concatenate([np.ones(n), self._oshare])[idx]
        share = np.where(moving_own, 0.5, np.where(is_own, 1.0, oshare))
        rel = np.where(valid[..., None], rel, 0.0)
        return rel, np.where(valid[..., None], vj, 0.0), radius, share, valid, min_gap

    def _choose(self, v_pref: FloatArray, vel_i: FloatArray, run: BoolArray,
                others_xy: FloatArray, others_vel: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(velocity (N, 2), min gap (N,)) from the method."""
        p = self.p
        rel, vj, radius, share, valid, gap = self._neighbours(run, others_xy, others_vel)
        if p.method == "sample":
            return sample_velocity(v_pref, vel_i, rel, vj, radius, share, valid,
                                   p.catchup_speed, p.horizon_s), gap
        point, nrm = orca_lines(rel, vel_i[:, None, :] - vj, vel_i[:, None, :], radius, share,
                                p.horizon_s, self.T)
        v, _ = solve_lines(v_pref, point, nrm, valid, p.catchup_speed)
        hit = np.hypot(*(v - v_pref).T) > 1e-9
        if hit.any():  # everybody keeps right: symmetric conflicts do not stall
            v2, _ = solve_lines(rot(v_pref, -p.bias_rad), point, nrm, valid, p.catchup_speed)
            v = np.where(hit[:, None], v2, v)
        return v, gap

    def _occupied(
        self, goal: FloatArray, done: BoolArray, others_xy: FloatArray
    ) -> tuple[BoolArray, FloatArray]:
        """Robots whose nominal has ended on a goal another robot stands on (inside its
        margin), and where they stop instead: at the margin, on the side they come from
        (compiled; `_occupied_numpy` states the same)."""
        p, n = self.p, self.n
        reach = 2 * p.radius_m + np.concatenate(
            [np.full(n, p.margin_m), self._omargin])
        return occupied_kernel(  # type: ignore[no-any-return]
            np.ascontiguousarray(goal, dtype=float), np.ascontiguousarray(done, dtype=bool),
            self.xy, np.ascontiguousarray(others_xy, dtype=float), reach, self.world)

    def _occupied_numpy(
        self, goal: FloatArray, done: BoolArray, others_xy: FloatArray
    ) -> tuple[BoolArray, FloatArray]:
        p, n = self.p, self.n
        pos = np.concatenate([self.xy, others_xy])
        reach = 2 * p.radius_m + np.concatenate(
            [np.full(n, p.margin_m), self._omargin])
        d = goal[:, None, :2] - pos[None, :, :]
        dist = np.hypot(d[..., 0], d[..., 1])
        dist[np.arange(n), np.arange(n)] = np.inf
        dist[:, :n][self.world[:, None] != self.world[None, :]] = np.inf
        dist = np.where(np.isfinite(dist), dist, np.inf)
        j = np.argmin(dist, axis=1) if pos.shape[0] else np.zeros(n, dtype=int)
        rows = np.arange(n)
        blocked = done & (dist[rows, j] < reach[j]) if pos.shape[0] else np.zeros(n, bool)
        away = self.xy - pos[j]
        al = np.hypot(away[:, 0], away[:, 1])
        unit = away / np.where(al > 1e-9, al, 1.0)[:, None]
        target = pos[j] + unit * (reach[j] + 0.01)[:, None]
        return blocked, np.where(blocked[:, None], target, goal[:, :2])

    def _brake(
        self, xy_next: FloatArray, speed_next: FloatArray, run: BoolArray,
        others_next: FloatArray,
    ) -> tuple[BoolArray, BoolArray]:
        """The last safety net under the velocity choice, which a unicycle cannot always
        follow: (stop, slow). `stop`: moving on would bring the carrot inside half the
        margin of a neighbour and closer than now (it stays where it is). `slow`: it would
        come within its braking distance at `brake_accel` of that (it decelerates)."""
        p, n = self.p, self.n
        x = self.excess
        lim_own = 2 * p.radius_m + 0.5 * p.margin_m + x[:, None] + x[None, :]
        lim_oth = 2 * p.radius_m + 0.5 * self._omargin[None, :] + x[:, None] + self._ox[None, :]
        reach = (speed_next**2 / (2.0 * p.brake_accel))[:, None]
        stop = np.zeros(n, dtype=bool)
        other_world = self.world[:, None] != self.world[None, :]
        old = pair_gaps(self.xy, self.xy)
        old_o = pair_gaps(self.xy, others_next)
        slow = np.zeros(n, dtype=bool)
        for _ in range(3):
            nxt = np.where(stop[:, None] | ~run[:, None], self.xy, xy_next)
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

    def _unicycle(
        self, v: FloatArray, nom_next: FloatArray, constrained: BoolArray, hold: BoolArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The carrots one period on as unicycles towards velocity v: (xy, heading, speed,
        heading change). Slow and free, a carrot turns to the nominal heading (the goal's).
        Compiled; `_unicycle_numpy` states the same."""
        p, T, m = self.p, self.T, self.p.radius_m
        return unicycle_kernel(  # type: ignore[no-any-return]
            np.ascontiguousarray(v, dtype=float), np.ascontiguousarray(nom_next, dtype=float),
            np.ascontiguousarray(constrained, dtype=bool), np.ascontiguousarray(hold, dtype=bool),
            self.xy, self.heading, self.speed, T, p.max_turn * T, p.max_accel * T,
            p.catchup_speed, FIELD.x_min + m, FIELD.x_max - m, FIELD.y_min + m, FIELD.y_max - m)

    def _unicycle_numpy(
        self, v: FloatArray, nom_next: FloatArray, constrained: BoolArray, hold: BoolArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        p, T = self.p, self.T
        spd = np.hypot(v[:, 0], v[:, 1])
        h_want = np.where(spd > 0.02, np.arctan2(v[:, 1], v[:, 0]),
                          np.where(constrained | hold, self.heading, nom_next[:, 2]))
        dh = np.clip(wrap_angle(h_want - self.heading), -p.max_turn * T, p.max_turn * T)
        h_new = wrap_angle(self.heading + dh)
        s_tgt = spd * np.maximum(0.0, np.cos(wrap_angle(h_want - h_new)))
        s_new = np.clip(s_tgt, self.speed - p.max_accel * T, self.speed + p.max_accel * T)
        s_new = np.clip(s_new, 0.0, p.catchup_speed)
        h_mid = self.heading + 0.5 * dh
        ds = 0.5 * (self.speed + s_new) * T
        step = ds[:, None] * np.stack([np.cos(h_mid), np.sin(h_mid)], -1)
        return FIELD.clamp(self.xy + step, p.radius_m), h_new, s_new, dh

    def step(
        self, t: float, nom_now: FloatArray, nom_next: FloatArray, nom_vel: FloatArray,
        run: BoolArray, pose: FloatArray, goal: FloatArray, nominal_done: BoolArray,
        others_xy: FloatArray | None = None, others_vel: FloatArray | None = None,
        world: NDArray[np.int64] | None = None, others_span: FloatArray | None = None,
        others_peer: BoolArray | None = None, others_moving: BoolArray | None = None,
        estimate: FloatArray | None = None, behind: FloatArray | None = None,
        others_excess: FloatArray | None = None,
    ) -> AvoidResult:
        """Shape the references of tick t (s) for t + T.

        nom_now / nom_next (N, 3): nominal reference at t and t + T; nom_vel (N, 2) its
        (v, omega) at t + T; run: rows being tracked; pose (N, 3): where the other rows
        are (their carrot rests there); goal (N, 3); nominal_done: the nominal has ended.
        others_xy / others_vel (M, 2): robots not of this instance, extrapolated to t.
        world (N,): field of each slot; carrots of different worlds ignore each other
        (the others are on every world). others_span (M,): how far back each other's pose
        was taken (t - its capture time, s), for its uncertainty. others_peer (M,): the row
        is another instance's carrot (its intent, soccer/control/peers.py): margin_m as
        between carrots, no uncertainty, and, if others_moving, half of the avoidance.
        estimate (N, 2+): each robot's predicted position at t + T (NaN: unknown), and
        behind (N,): how far its last measured pose was from its carrot at that capture
        time (m, NaN: unknown), for the leash (`leash_m`) and the disk enlargement
        (`error_decay`); others_excess (M,): the enlargement of each other robot (a peer's
        from its intent), m."""
        if world is not None:
            self.world = np.asarray(world, dtype=np.int64).reshape(self.n)
        p, T = self.p, self.T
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
        self._omargin = np.where(peer, p.margin_m, p.other_margin_m + pad)
        self._oshare = np.where(moving, 0.5, np.where(peer, 1.0, p.other_share))
        self._ox = (np.zeros(oxy.shape[0]) if others_excess is None
                    else np.nan_to_num(np.asarray(others_excess, float).reshape(-1)))
        self.error, self.excess = error_peak(self.error, behind, run, p.error_decay * T,
                                             0.5 * p.margin_m)
        rest = ~run
        self.xy[rest] = pose[rest, :2]
        self.heading[rest] = np.nan_to_num(pose[rest, 2])
        self.speed[rest] = 0.0
        self.on_nominal[rest] = True
        vel_i = self.speed[:, None] * np.stack([np.cos(self.heading), np.sin(self.heading)], -1)
        p0, p1 = nom_now[:, :2], nom_next[:, :2]
        done = np.asarray(nominal_done, dtype=bool) & run
        blocked, target = self._occupied(goal, done, oxy)
        p0 = np.where(blocked[:, None], target, p0)
        p1 = np.where(blocked[:, None], target, p1)
        off = np.where(run[:, None], p0 - self.xy, 0.0)
        v_pref = np.where(run[:, None], (p1 - p0) / T + off / p.rejoin_s, 0.0)
        sp = np.hypot(v_pref[:, 0], v_pref[:, 1])
        v_pref *= np.minimum(1.0, p.catchup_speed / np.maximum(sp, 1e-12))[:, None]
        v_pref = np.nan_to_num(v_pref)
        if p.method == "none":
            v, gap = v_pref, self._neighbours(run, oxy, ovel)[5]
        else:
            v, gap = self._choose(v_pref, vel_i, run, oxy, ovel)
        constrained = run & (np.hypot(*(v - v_pref).T) > 1e-9)
        gap_nom = np.hypot(*off.T)
        close = (gap_nom < 2e-3) & (np.abs(wrap_angle(nom_now[:, 2] - self.heading)) < 0.05)
        # at rest by the goal: onto it, then turn on the spot to the goal heading
        snap = done & (gap_nom < 0.01) & ~constrained & ~blocked
        close |= snap & (np.abs(wrap_angle(nom_next[:, 2] - self.heading)) < 0.05)
        passing = run & ~constrained & ~blocked & (self.on_nominal | close)
        ref_next = np.array(nom_next, dtype=float, copy=True)
        ref_vel = np.array(nom_vel, dtype=float, copy=True)
        xy_new, h_new, s_new, dh = self._unicycle(v, nom_next, constrained, blocked)
        xy_next = np.where(passing[:, None], p1, xy_new)
        passing_was = passing.copy()
        stop = slow = np.zeros(self.n, dtype=bool)
        if p.method != "none":
            s_next = np.where(passing, nom_vel[:, 0], s_new)
            stop, slow = self._brake(xy_next, s_next, run, oxy + ovel * T)
        # only with another robot within sensing range: alone, a carrot needs no margin kept
        # (and the paper's single-robot runs keep their reference, docs/control.md)
        wait, leash_f = leash(self.xy, xy_next, run & ~stop & (gap <= p.sense_m), estimate,
                              behind, p.leash_m)
        passing &= ~(stop | slow | wait)
        if slow.any():  # decelerate along the new heading
            s_slow = np.maximum(self.speed - p.brake_accel * T, 0.0)
            s_new[slow] = np.minimum(s_new[slow], s_slow[slow])
            ds = 0.5 * (self.speed[slow] + s_new[slow]) * T
            hm = self.heading[slow] + 0.5 * dh[slow]
            xy_new[slow] = self.xy[slow] + ds[:, None] * np.stack([np.cos(hm), np.sin(hm)], -1)
        s_new[stop], xy_new[stop] = 0.0, self.xy[stop]
        if wait.any():  # along its heading, slower, at the leash's factor
            f = leash_f[wait]
            s_new[wait] = f * np.minimum(s_new[wait], np.where(
                passing_was[wait], nom_vel[wait, 0], s_new[wait]))
            hw = h_new[wait]
            xy_new[wait] = self.xy[wait] + (s_new[wait] * T)[:, None] * np.stack(
                [np.cos(hw), np.sin(hw)], -1)
        shaped = run & ~passing
        turn = shaped & snap & ~stop
        if turn.any():
            xy_new[turn], s_new[turn] = p1[turn], 0.0
            dh[turn] = np.clip(wrap_angle(nom_next[turn, 2] - self.heading[turn]),
                               -p.max_turn * T, p.max_turn * T)
            h_new[turn] = wrap_angle(self.heading[turn] + dh[turn])
        ref_next[shaped, :2] = xy_new[shaped]
        ref_next[shaped, 2] = h_new[shaped]
        ref_vel[shaped, 0] = s_new[shaped]
        ref_vel[shaped, 1] = dh[shaped] / T
        self.xy[passing] = p1[passing]
        self.heading[passing] = nom_next[passing, 2]
        self.speed[passing] = nom_vel[passing, 0]
        self.xy[shaped] = xy_new[shaped]
        self.heading[shaped] = h_new[shaped]
        self.speed[shaped] = s_new[shaped]
        self.on_nominal = passing | rest
        j = self._head
        self._ht[j] = t + T
        # the reference of each robot at t + T (a robot at rest: its nominal, e.g. the goal)
        self._hxy[j] = np.where(rest[:, None] & np.isfinite(p1), p1, self.xy)
        self._head = (j + 1) % len(self._ht)
        return AvoidResult(ref_next=ref_next, ref_vel=ref_vel, active=shaped,
                           constrained=constrained, blocked=blocked, min_gap_m=gap, v_cmd=v,
                           waiting=wait)
