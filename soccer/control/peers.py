"""Robots of other control instances, as their own instance plans them (pure, small).

Every control instance publishes, once a tick, its robots' *intent*
(`soccer.kernel.messages.Intent` on `soccer/control/{instance}/intent`): each robot's carrot
(the reference avoidance shapes, soccer/control/avoid.py) at the time `t` it is for, its
velocity, whether the robot is driven (and so takes its half of the avoidance), and its
nominal reference ahead. Another instance's avoidance then treats these robots like its own
carrots, reciprocally (each side takes half), instead of extrapolating their delayed poses:
the poses show the past, and the past is wrong exactly while the other instance avoids
(docs/control.md, "Avoidance", two instances).

`PeerIntents` keeps the newest intent per robot id; `now(t)` gives those fresher than
`max_age_s`, rolled to t along their carrot velocity. A robot without a fresh intent is
left to the pose extrapolation (`soccer.control.others`). `merge` combines both views into
the neighbour arrays `Avoider.step` takes. `intent_of` builds an instance's own intent
from its loop. The control service feeds `PeerIntents` from zenoh; the offline experiment
(soccer/tools/scenarios.py) hands the intents of one tick to the other loops for the next.
Units: m, s, m/s. No clocks, no I/O.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.convert import finite_paths
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import MAX_ROBOTS, Intent, IntentRobot

if TYPE_CHECKING:
    from soccer.control.loop import ControlLoop

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
INTENT = codec(Intent)
_Intent, _IntentRobot = INTENT.struct, codec(IntentRobot).struct


class IntentRobotLike(Protocol):
    robot_id: int
    x: float
    y: float
    vx: float
    vy: float
    active: bool
    excess_m: float


@dataclass(frozen=True)
class PeerParams:
    max_age_s: float = 0.5
    """An intent older than this (its t to now) is not used: the pose extrapolation is, s."""


@dataclass(frozen=True)
class PeerView:
    """Robots of other instances at one time: ids (P,), carrot positions (P, 2) m, carrot
    velocities (P, 2) m/s, active (P,): driven (they take half of the avoidance)."""

    ids: IntArray
    xy: FloatArray
    vel: FloatArray
    active: BoolArray
    excess: FloatArray
    """(P,) how much each disk is enlarged (its tracking error), m."""


@dataclass(frozen=True)
class Neighbours:
    """What `Avoider.step` gets about robots this loop does not drive (M rows): position at
    the tick (m), velocity (m/s), extrapolation span (s; 0 for peers), `peer` (from an
    intent: margin and share as for a carrot of this instance) and `moving` (a peer that
    avoids too: it takes half)."""

    xy: FloatArray
    vel: FloatArray
    span: FloatArray
    peer: BoolArray
    moving: BoolArray
    excess: FloatArray


class PeerIntents:
    """The newest intent per robot id of other instances (not ours)."""

    def __init__(self, exclude: Iterable[int] = (), params: PeerParams | None = None) -> None:
        self.p = params or PeerParams()
        self.exclude = {int(i) for i in exclude}
        self._t = np.full(MAX_ROBOTS, -np.inf)
        self._xy = np.zeros((MAX_ROBOTS, 2))
        self._vel = np.zeros((MAX_ROBOTS, 2))
        self._active = np.zeros(MAX_ROBOTS, dtype=bool)
        self._excess = np.zeros(MAX_ROBOTS)
        self.received = 0

    def add(self, t: float, robots: Iterable[IntentRobotLike]) -> None:
        """One decoded intent (its `t`, s, and robots); older than what is held: ignored."""
        self.received += 1
        for r in robots:
            rid = int(r.robot_id)
            if rid in self.exclude or not 0 <= rid < MAX_ROBOTS or not t > self._t[rid]:
                continue
            self._t[rid] = t
            self._xy[rid] = (r.x, r.y)
            self._vel[rid] = (r.vx, r.vy)
            self._active[rid] = bool(r.active)
            self._excess[rid] = r.excess_m

    def now(self, t: float) -> PeerView:
        """The robots with an intent no older than `max_age_s` at t (s), rolled to t."""
        if not self.received:  # (no other instance: the common case, kept cheap)
            return PeerView(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2)),
                            np.zeros(0, dtype=bool), np.zeros(0))
        age = t - self._t
        ids = np.flatnonzero(np.isfinite(self._t) & (age <= self.p.max_age_s))
        span = age[ids][:, None]
        return PeerView(ids.astype(np.int64), self._xy[ids] + self._vel[ids] * span,
                        self._vel[ids].copy(), self._active[ids].copy(),
                        self._excess[ids].copy())


def merge(
    others_ids: IntArray | None, others_xy: FloatArray, others_vel: FloatArray,
    others_span: FloatArray, peers: PeerView | None,
) -> Neighbours:
    """Pose-extrapolated robots (M, ids optional) and peers (P) as one neighbour set: a robot
    with a fresh intent is taken from it (its pose rows are dropped), the rest from poses."""
    xy = np.asarray(others_xy, float).reshape(-1, 2)
    vel = np.asarray(others_vel, float).reshape(-1, 2)
    span = np.asarray(others_span, float).reshape(-1)
    m = xy.shape[0]
    if peers is None or peers.ids.size == 0:
        return Neighbours(xy, vel, span, np.zeros(m, dtype=bool), np.zeros(m, dtype=bool),
                          np.zeros(m))
    keep = (np.ones(m, dtype=bool) if others_ids is None
            else ~np.isin(np.asarray(others_ids), peers.ids))
    p = peers.ids.size
    return Neighbours(
        np.concatenate([xy[keep], peers.xy]), np.concatenate([vel[keep], peers.vel]),
        np.concatenate([span[keep], np.zeros(p)]),
        np.concatenate([np.zeros(int(keep.sum()), dtype=bool), np.ones(p, dtype=bool)]),
        np.concatenate([np.zeros(int(keep.sum()), dtype=bool), peers.active]),
        np.concatenate([np.zeros(int(keep.sum())), peers.excess]),
    )


def intent_of(loop: ControlLoop, instance: str, t: float, path_points: int = 4,
              path_dt_s: float = 0.25) -> Any:
    """The intent struct (`Intent`) of `loop` after its tick at t (s): every robot whose
    carrot is known, at t + period; `path`: its nominal reference every `path_dt_s` ahead.
    None when the loop has no avoidance (no carrots)."""
    av = loop.avoider
    if av is None:
        return None
    t_for = t + loop.params.period_s
    vel = av.speed[:, None] * np.stack([np.cos(av.heading), np.sin(av.heading)], -1)
    ok = np.isfinite(av.xy).all(axis=1) & np.isfinite(vel).all(axis=1)
    active = loop.last_run
    ahead = [loop.refs.sample(t_for + k * path_dt_s)[0][:, :2] for k in range(1, path_points + 1)]
    pts = np.round(np.stack(ahead, axis=1), 4) if ahead else np.zeros((loop.n, 0, 2))
    xy, v = np.round(av.xy, 5).tolist(), np.clip(np.round(vel, 5), -10, 10).tolist()
    ex = np.clip(np.round(av.excess, 4), 0.0, 10.0).tolist()
    paths, act = finite_paths(pts), active.tolist()
    robots = [
        _IntentRobot(robot_id=loop.robot_ids[i], x=xy[i][0], y=xy[i][1], vx=v[i][0],
                     vy=v[i][1], active=bool(act[i]), excess_m=ex[i], path=paths[i])
        for i in np.flatnonzero(ok).tolist()
    ]
    return _Intent(instance=instance, t=t_for, path_dt_s=path_dt_s, robots=robots)
