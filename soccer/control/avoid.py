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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid_kernel import history_kernel, occupied_kernel, unicycle_kernel
from soccer.control.avoid_step_kernel import finish_kernel, gather_kernel, prologue_kernel
from soccer.control.orca import sample_velocity
from soccer.control.orca_kernel import choose_kernel
from soccer.kernel.field import FIELD, ROBOT_RADIUS_M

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
        r = self.p.radius_m
        self._box = (FIELD.x_min + r, FIELD.x_max - r, FIELD.y_min + r, FIELD.y_max - r)
        p, T = self.p, self.T
        # the kernels' scalar arguments (soccer/control/avoid_step_kernel.py, orca_kernel.py)
        self._pro = (T, p.radius_m, p.margin_m, p.other_margin_m, p.other_uncertainty,
                     p.other_share, p.error_decay * T, p.rejoin_s, p.catchup_speed)
        self._orca = (p.horizon_s, T, p.catchup_speed, math.cos(-p.bias_rad),
                      math.sin(-p.bias_rad))
        self._fin = (p.method != "none", T, p.radius_m, p.margin_m, p.max_turn, p.max_accel,
                     p.catchup_speed, p.brake_accel, p.sense_m, p.leash_m, *self._box)

    def reset(self, mask: BoolArray, pose: FloatArray) -> None:
        """Carrots of `mask` restart at `pose` (N, 3) at rest (a fresh nominal starts there)."""
        m = np.asarray(mask, dtype=bool)
        self.xy[m] = pose[m, :2]
        self.heading[m] = pose[m, 2]
        self.speed[m] = 0.0
        self.on_nominal[m] = True

    def history_at(self, t: FloatArray) -> FloatArray:
        """Carrot positions (N, 2) at times t (N,) by linear interpolation (NaN: unknown);
        compiled (soccer/control/avoid_kernel.py), the same as
        `avoid_numpy.history_at_numpy`."""
        return history_kernel(self._ht, self._hxy,  # type: ignore[no-any-return]
                              np.ascontiguousarray(t, dtype=float).reshape(self.n))

    def _occupied(
        self, goal: FloatArray, done: BoolArray, others_xy: FloatArray
    ) -> tuple[BoolArray, FloatArray]:
        """Robots whose nominal has ended on a goal another robot stands on (inside its
        margin), and where they stop instead: at the margin, on the side they come from
        (compiled; `avoid_numpy.occupied_numpy` states the same)."""
        p, n = self.p, self.n
        reach = 2 * p.radius_m + np.concatenate(
            [np.full(n, p.margin_m), self._omargin])
        return occupied_kernel(  # type: ignore[no-any-return]
            np.ascontiguousarray(goal, dtype=float), np.ascontiguousarray(done, dtype=bool),
            self.xy, np.ascontiguousarray(others_xy, dtype=float), reach, self.world)

    def _unicycle(
        self, v: FloatArray, nom_next: FloatArray, constrained: BoolArray, hold: BoolArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The carrots one period on as unicycles towards velocity v: (xy, heading, speed,
        heading change). Slow and free, a carrot turns to the nominal heading (the goal's).
        Compiled; `avoid_numpy.unicycle_numpy` states the same."""
        p, T = self.p, self.T
        return unicycle_kernel(  # type: ignore[no-any-return]
            np.ascontiguousarray(v, dtype=float), np.ascontiguousarray(nom_next, dtype=float),
            np.ascontiguousarray(constrained, dtype=bool), np.ascontiguousarray(hold, dtype=bool),
            self.xy, self.heading, self.speed, T, p.max_turn * T, p.max_accel * T,
            p.catchup_speed, *self._box)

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
        from its intent), m.

        Compiled (soccer/control/avoid_step_kernel.py); `avoid_numpy.step_numpy` is the
        same in numpy."""
        if world is not None:
            self.world = np.ascontiguousarray(world, dtype=np.int64).reshape(self.n)
        p, n, f64 = self.p, self.n, np.float64
        run = np.ascontiguousarray(run, dtype=np.bool_).reshape(n)
        done = np.ascontiguousarray(nominal_done, dtype=np.bool_).reshape(n)
        oxy = _NO_XY if others_xy is None else np.ascontiguousarray(
            others_xy, dtype=f64).reshape(-1, 2)
        m = oxy.shape[0]
        ovel = np.zeros((m, 2)) if others_vel is None else _c(others_vel, f64, (m, 2))
        span = np.zeros(m) if others_span is None else _c(others_span, f64, m)
        oexcess = np.zeros(m) if others_excess is None else _c(others_excess, f64, m)
        no = np.zeros(m, dtype=np.bool_)
        peer = no if others_peer is None else _c(others_peer, np.bool_, m)
        moving = no if others_moving is None else _c(others_moving, np.bool_, m)
        has_b, has_e = behind is not None, estimate is not None
        b = np.ascontiguousarray(behind, dtype=f64).reshape(n) if has_b else np.full(n, np.nan)
        est = np.ascontiguousarray(estimate, dtype=f64) if has_e else np.full((n, 2), np.nan)
        nom_now, nom_next, nom_vel = (np.ascontiguousarray(nom_now, dtype=f64),
                                      np.ascontiguousarray(nom_next, dtype=f64),
                                      np.ascontiguousarray(nom_vel, dtype=f64))
        (self.excess, self._omargin, self._oshare, self._ox, vel_i, blocked, p1, off, v_pref,
         dist, gap) = prologue_kernel(
            run, np.ascontiguousarray(pose, dtype=f64), nom_now, nom_next,
            np.ascontiguousarray(goal, dtype=f64), done, oxy, ovel, span, peer, moving, oexcess,
            b, has_b, self.xy, self.heading, self.speed, self.on_nominal, self.error,
            self.world, *self._pro)
        if p.method == "none":
            v = v_pref
        else:
            idx = np.argsort(dist, axis=1)[:, :min(p.neighbours, n + m)].copy()
            rel, vj, radius, share, valid = gather_kernel(
                idx, dist, self.xy, oxy, vel_i, ovel, run, self.excess, self._omargin,
                self._ox, self._oshare, p.radius_m, p.margin_m, p.sense_m)
            if p.method == "sample":
                v = sample_velocity(v_pref, vel_i, rel, vj, radius, share, valid,
                                    p.catchup_speed, p.horizon_s)
            else:
                v = choose_kernel(v_pref, vel_i, rel, vj, radius, share, valid, *self._orca)
        j = self._head
        ref_next, ref_vel, shaped, constrained, wait = finish_kernel(
            t, v, v_pref, run, nom_now, nom_next, nom_vel, p1, off, blocked, done, gap, est,
            has_e, b, has_b, oxy, ovel, self.world, self.excess, self._omargin, self._ox,
            self.xy, self.heading, self.speed, self.on_nominal, self._ht, self._hxy, j,
            *self._fin)
        self._head = (j + 1) % len(self._ht)
        return AvoidResult(ref_next=ref_next, ref_vel=ref_vel, active=shaped,
                           constrained=constrained, blocked=blocked, min_gap_m=gap, v_cmd=v,
                           waiting=wait)


_NO_XY = np.zeros((0, 2))


def _c(a: object, dtype: type, shape: int | tuple[int, int]) -> NDArray[Any]:
    """`a` as a C-contiguous array of `dtype` and `shape` (no copy when it is one)."""
    out: NDArray[Any] = np.ascontiguousarray(a, dtype=dtype).reshape(shape)
    return out
