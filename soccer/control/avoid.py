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
    other_share: float = 1.0
    """Share of the avoidance a robot takes against an `others` robot (1: all of it)."""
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


def _rot(v: FloatArray, a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def orca_lines(
    rel_p: FloatArray, rel_v: FloatArray, vel: FloatArray, radius: FloatArray, share: FloatArray,
    tau: float, dt: float,
) -> tuple[FloatArray, FloatArray]:
    """ORCA half-planes {v : n . (v - point) >= 0} for (N, K) pairs: (point, n) each (N, K, 2).

    rel_p = p_j - p_i, rel_v = v_i - v_j, vel = v_i (N, 1, 2) broadcast, radius (N, K)
    combined, share (N, K) of the avoidance i takes; tau the horizon, dt the period (s)."""
    dist2 = (rel_p**2).sum(-1)
    r2 = radius**2
    apart = dist2 > r2
    w = rel_v - rel_p / tau
    w2 = (w**2).sum(-1)
    dot1 = (w * rel_p).sum(-1)
    cutoff = apart & (dot1 < 0) & (dot1**2 > r2 * w2)
    # cut-off circle (and the colliding case, with the period instead of the horizon)
    w_in = np.where(apart[..., None], w, rel_v - rel_p / dt)
    wl = np.sqrt((w_in**2).sum(-1))
    unit_w = w_in / np.maximum(wl, 1e-12)[..., None]
    inv = np.where(apart, 1.0 / tau, 1.0 / dt)
    u_circle = (radius * inv - wl)[..., None] * unit_w
    # legs
    leg = np.sqrt(np.maximum(dist2 - r2, 0.0))
    x, y = rel_p[..., 0], rel_p[..., 1]
    left = (x * w[..., 1] - y * w[..., 0]) > 0
    d_left = np.stack([x * leg - y * radius, x * radius + y * leg], -1)
    d_right = -np.stack([x * leg + y * radius, -x * radius + y * leg], -1)
    d = np.where(left[..., None], d_left, d_right) / np.maximum(dist2, 1e-12)[..., None]
    u_leg = (rel_v * d).sum(-1)[..., None] * d - rel_v
    use_circle = cutoff | ~apart
    u = np.where(use_circle[..., None], u_circle, u_leg)
    n_circle = unit_w
    n_leg = np.stack([-d[..., 1], d[..., 0]], -1)  # left normal of the leg direction
    n = np.where(use_circle[..., None], n_circle, n_leg)
    point = vel + share[..., None] * u
    return point, n


def solve_lines(
    v_pref: FloatArray, point: FloatArray, n: FloatArray, valid: BoolArray, vmax: float
) -> tuple[FloatArray, BoolArray]:
    """argmin |v - v_pref| over v in every valid half-plane and |v| <= vmax, per robot.

    Returns (v (N, 2), feasible (N,)); infeasible rows get the least-violating candidate."""
    N, K = valid.shape
    n = np.where(valid[..., None], n, 0.0)
    point = np.where(valid[..., None], point, 0.0)
    c = (n * point).sum(-1)  # n . v >= c
    sp = np.hypot(v_pref[:, 0], v_pref[:, 1])
    cands = [np.where((sp > vmax)[:, None], v_pref * (vmax / np.maximum(sp, 1e-12))[:, None],
                      v_pref)[:, None, :]]
    viol = c - (n * v_pref[:, None, :]).sum(-1)  # > 0: v_pref violates line k
    cands.append(v_pref[:, None, :] + np.maximum(viol, 0.0)[..., None] * n)
    # pairwise intersections n_k . v = c_k, n_l . v = c_l
    a, b = n[:, :, None, :], n[:, None, :, :]
    det = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    ck, cl = c[:, :, None], c[:, None, :]
    ok = np.abs(det) > 1e-9
    sd = np.where(ok, det, 1.0)
    vx = (ck * b[..., 1] - cl * a[..., 1]) / sd
    vy = (a[..., 0] * cl - b[..., 0] * ck) / sd
    inter = np.stack([np.where(ok, vx, np.nan), np.where(ok, vy, np.nan)], -1)
    cands.append(inter.reshape(N, K * K, 2))
    # line k with the circle |v| = vmax: foot c_k n_k plus/minus along the line
    foot = c[..., None] * n
    h = np.sqrt(np.maximum(vmax**2 - c**2, 0.0))[..., None]
    along = np.stack([-n[..., 1], n[..., 0]], -1)
    ring = (c**2 <= vmax**2) & valid
    for s in (1.0, -1.0):
        cands.append(np.where(ring[..., None], foot + s * h * along, np.nan))
    cands.append(np.zeros((N, 1, 2)))
    cand = np.concatenate(cands, axis=1)  # (N, C, 2)
    slack = (n[:, None, :, :] * cand[:, :, None, :]).sum(-1) - c[:, None, :]  # (N, C, K)
    worst = np.where(valid[:, None, :], -slack, -np.inf).max(-1)
    worst = np.maximum(worst, np.hypot(cand[..., 0], cand[..., 1]) - vmax)
    worst = np.where(np.isnan(worst), np.inf, worst)
    feasible = worst <= 1e-7
    cost = ((cand - v_pref[:, None, :]) ** 2).sum(-1)
    cost = np.where(feasible, cost, np.inf)
    best = np.argmin(cost, axis=1)
    any_ok = feasible.any(axis=1)
    best = np.where(any_ok, best, np.argmin(worst, axis=1))
    return cand[np.arange(N), best], np.asarray(any_ok, dtype=bool)


def sample_velocity(
    v_pref: FloatArray, vel_i: FloatArray, rel_p: FloatArray, vel_j: FloatArray,
    radius: FloatArray, share: FloatArray, valid: BoolArray, vmax: float, horizon: float,
) -> FloatArray:
    """The sampling planner: the best of candidate velocities by deviation + collision time.

    Cost of a candidate v: |v - v_pref| / vmax + w / (time to the first collision), the
    penalty of the sampled reciprocal velocity obstacles (van den Berg, Lin, Manocha 2008);
    against a neighbour that shares the avoidance (share 0.5) the candidate is checked as
    the reciprocal velocity 2 v - v_i. rel_p = p_j - p_i (N, K, 2), vel_i (N, 2) current
    velocity, vel_j neighbour velocities (N, K, 2), radius / share (N, K)."""
    N = v_pref.shape[0]
    base = np.arctan2(v_pref[:, 1], v_pref[:, 0])
    offs = np.radians(np.arange(-150, 151, 25))
    speeds = vmax * np.array([0.25, 0.5, 0.75, 1.0])
    ang = base[:, None, None] + offs[None, :, None]
    grid = np.stack([np.cos(ang) * speeds, np.sin(ang) * speeds], -1).reshape(N, -1, 2)
    cand = np.concatenate([v_pref[:, None, :], grid, np.zeros((N, 1, 2))], axis=1)  # (N, C, 2)
    # first time |rel_p - (v - v_j) t| = radius, per candidate and neighbour
    vi = vel_i[:, None, None, :]
    dv = (cand[:, :, None, :] - vi) / share[:, None, :, None] + vi - vel_j[:, None, :, :]
    p = rel_p[:, None, :, :]
    aa = (dv**2).sum(-1)
    bb = (p * dv).sum(-1)  # |p - dv t|^2 = |p|^2 - 2 bb t + aa t^2
    cc = (p**2).sum(-1) - radius[:, None, :] ** 2
    disc = bb**2 - aa * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_hit = np.where(disc >= 0, (bb - np.sqrt(np.maximum(disc, 0))) / np.maximum(aa, 1e-12),
                         np.inf)
    t_hit = np.where(cc <= 0, np.where(bb > 0, 0.0, np.inf), t_hit)  # overlapping: closing?
    t_hit = np.where((t_hit < 0) | ~valid[:, None, :], np.inf, t_hit)
    ttc = t_hit.min(-1)
    dev = np.hypot(*(cand - v_pref[:, None, :]).transpose(2, 0, 1)) / vmax
    left = ((v_pref[:, None, 0] * cand[..., 1] - v_pref[:, None, 1] * cand[..., 0]) > 1e-9)
    cost = dev + 0.3 / np.maximum(np.where(ttc > horizon, np.inf, ttc), 1e-3) + 0.02 * left
    return cand[np.arange(N), np.argmin(cost, axis=1)]


def pair_gaps(a: FloatArray, b: FloatArray) -> FloatArray:
    """(len(a), len(b)) centre distances; equal indices of the same array and NaN: inf."""
    d = a[:, None, :] - b[None, :, :]
    g = np.hypot(d[..., 0], d[..., 1])
    if a is b:
        np.fill_diagonal(g, np.inf)
    return np.where(np.isfinite(g), g, np.inf)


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

    def reset(self, mask: BoolArray, pose: FloatArray) -> None:
        """Carrots of `mask` restart at `pose` (N, 3) at rest (a fresh nominal starts there)."""
        m = np.asarray(mask, dtype=bool)
        self.xy[m] = pose[m, :2]
        self.heading[m] = pose[m, 2]
        self.speed[m] = 0.0
        self.on_nominal[m] = True

    def history_at(self, t: FloatArray) -> FloatArray:
        """Carrot positions (N, 2) at times t (N,) by linear interpolation (NaN: unknown)."""
        order = np.argsort(self._ht)
        ht, hxy = self._ht[order], self._hxy[order]
        t = np.asarray(t, dtype=float)
        out = np.full((self.n, 2), np.nan)
        ok = np.isfinite(t) & (t >= ht[np.isfinite(ht)].min(initial=np.inf))
        if not ok.any():
            return out
        k = np.clip(np.searchsorted(ht, t, side="right") - 1, 0, len(ht) - 2)
        t0, t1 = ht[k], ht[k + 1]
        f = np.where(np.isfinite(t1) & (t1 > t0), (t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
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
        min_gap = dist.min(axis=1) if m else np.full(n, np.inf)
        k = min(p.neighbours, m)
        idx = np.argsort(dist, axis=1)[:, :k] if m else np.zeros((n, 0), dtype=int)
        dk = np.take_along_axis(dist, idx, axis=1)
        valid = dk <= p.sense_m
        rel = np.take_along_axis(d, idx[..., None], axis=1)
        vj = allv[idx]
        is_own = own[idx]
        moving_own = is_own & run[np.minimum(idx, n - 1)]
        radius = 2 * p.radius_m + np.where(is_own, p.margin_m, p.other_margin_m)
        share = np.where(moving_own, 0.5, np.where(is_own, 1.0, p.other_share))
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
            v2, _ = solve_lines(_rot(v_pref, -p.bias_rad), point, nrm, valid, p.catchup_speed)
            v = np.where(hit[:, None], v2, v)
        return v, gap

    def _occupied(
        self, goal: FloatArray, done: BoolArray, others_xy: FloatArray
    ) -> tuple[BoolArray, FloatArray]:
        """Robots whose nominal has ended on a goal another robot stands on (inside its
        margin), and where they stop instead: at the margin, on the side they come from."""
        p, n = self.p, self.n
        pos = np.concatenate([self.xy, others_xy])
        reach = 2 * p.radius_m + np.concatenate(
            [np.full(n, p.margin_m), np.full(others_xy.shape[0], p.other_margin_m)])
        d = goal[:, None, :2] - pos[None, :, :]
        dist = np.hypot(d[..., 0], d[..., 1])
        dist[np.arange(n), np.arange(n)] = np.inf
        dist = np.where(np.isfinite(dist), dist, np.inf)
        j = np.argmin(dist, axis=1) if pos.shape[0] else np.zeros(n, dtype=int)
        rows = np.arange(n)
        blocked = done & (dist[rows, j] < reach[j]) if pos.shape[0] else np.zeros(n, bool)
        away = self.xy - pos[j]
        al = np.hypot(away[:, 0], away[:, 1])
        unit = away / np.where(al > 1e-9, al, 1.0)[:, None]
        target = pos[j] + unit * (reach[j] + 0.01)[:, None]
        return blocked, np.where(blocked[:, None], target, goal[:, :2])

    def _brake(self, xy_next: FloatArray, run: BoolArray, others_next: FloatArray) -> BoolArray:
        """Carrots that must stay where they are this period: moving on would bring them
        inside half the margin of a neighbour and closer than now (a last safety net
        under the velocity choice, which a unicycle cannot always follow)."""
        p, n = self.p, self.n
        lim_own = 2 * p.radius_m + 0.5 * p.margin_m
        lim_oth = 2 * p.radius_m + 0.5 * p.other_margin_m
        stop = np.zeros(n, dtype=bool)
        old = pair_gaps(self.xy, self.xy)
        old_o = pair_gaps(self.xy, others_next)
        for _ in range(3):
            nxt = np.where(stop[:, None] | ~run[:, None], self.xy, xy_next)
            new = pair_gaps(nxt, nxt)
            bad = (new < lim_own) & (new < old - 1e-9)
            new_o = pair_gaps(nxt, others_next)
            bad_o = (new_o < lim_oth) & (new_o < old_o - 1e-9)
            more = run & ~stop & (bad.any(axis=1) | bad_o.any(axis=1))
            if not more.any():
                break
            stop |= more
        return stop

    def _unicycle(
        self, v: FloatArray, nom_next: FloatArray, constrained: BoolArray, hold: BoolArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The carrots one period on as unicycles towards velocity v: (xy, heading, speed,
        heading change). Slow and free, a carrot turns to the nominal heading (the goal's)."""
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
    ) -> AvoidResult:
        """Shape the references of tick t (s) for t + T.

        nom_now / nom_next (N, 3): nominal reference at t and t + T; nom_vel (N, 2) its
        (v, omega) at t + T; run: rows being tracked; pose (N, 3): where the other rows
        are (their carrot rests there); goal (N, 3); nominal_done: the nominal has ended.
        others_xy / others_vel (M, 2): robots not of this instance, extrapolated to t."""
        p, T = self.p, self.T
        run = np.asarray(run, dtype=bool)
        oxy = np.zeros((0, 2)) if others_xy is None else np.asarray(others_xy, float).reshape(-1, 2)
        ovel = np.zeros_like(oxy) if others_vel is None else np.asarray(others_vel, float)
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
        stop = self._brake(xy_next, run, oxy + ovel * T)
        passing &= ~stop
        s_new[stop], xy_new[stop] = 0.0, self.xy[stop]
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
        self._hxy[j] = self.xy
        self._head = (j + 1) % len(self._ht)
        return AvoidResult(ref_next=ref_next, ref_vel=ref_vel, active=shaped,
                           constrained=constrained, blocked=blocked, min_gap_m=gap, v_cmd=v)
