"""Robots this control instance does not drive, as avoidance sees them (pure, small).

Fed with decoded poses (id, x, y, t_capture) of every robot seen that is not one of ours
(opponents, robots of another control instance, unknown markers) -- from whichever intake
the service uses (per-robot pose topics or per-camera detection frames). Keeps the last
`window` poses per id; the velocity is the least-squares slope of position over capture
time of the poses in the last `fit_s`; `now(t)` extrapolates every robot seen within
`max_age_s` to time t (s, the capture clock), the extrapolation span capped at
`max_extrapolate_s`. Units: m, s, m/s. No clocks, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.messages import MAX_ROBOTS

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OthersParams:
    window: int = 16
    fit_s: float = 0.15
    max_age_s: float = 3.0
    max_extrapolate_s: float = 2.0
    max_speed: float = 2.5
    """Estimated speeds are clipped to this (m/s): a noisy fit never flings a robot."""


class OtherRobots:
    def __init__(self, exclude: set[int] | None = None, params: OthersParams | None = None):
        self.p = params or OthersParams()
        self.exclude = set(exclude or ())
        w = self.p.window
        self._t = np.full((MAX_ROBOTS, w), np.nan)
        self._xy = np.full((MAX_ROBOTS, w, 2), np.nan)
        self._k = np.zeros(MAX_ROBOTS, dtype=np.int64)
        self._latest = np.full(MAX_ROBOTS, -np.inf)  # newest capture time per id (kept)
        self.span = np.zeros(0)

    def add(self, robot_id: int, x: float, y: float, t_capture: float) -> None:
        """One decoded pose (m, m, s). Ours, out of order or repeated ones are ignored."""
        rid = int(robot_id)
        if rid in self.exclude or not 0 <= rid < MAX_ROBOTS:
            return
        k = self._k[rid]
        last = self._t[rid, (k - 1) % self.p.window] if k else -np.inf
        if not t_capture > last:
            return
        j = k % self.p.window
        self._t[rid, j] = t_capture
        self._xy[rid, j] = (x, y)
        self._k[rid] = k + 1
        if np.isfinite(t_capture):  # the newest finite one: only later captures are taken
            self._latest[rid] = t_capture

    def forget(self, robot_id: int) -> None:
        """Drop every pose held for `robot_id` (its slot starts afresh)."""
        rid = int(robot_id)
        self._t[rid] = np.nan
        self._xy[rid] = np.nan
        self._k[rid] = 0
        self._latest[rid] = -np.inf

    def now(self, t: float) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """(ids (M,), positions (M, 2) at t, velocities (M, 2)) of the robots seen recently;
        `self.span` (M,) is then t - each one's newest capture time, s."""
        p = self.p
        latest = self._latest  # the row maxima of the finite capture times, kept by `add`
        ids = np.flatnonzero(t - latest <= p.max_age_s)  # (-inf: never seen)
        if ids.size == 0:
            self.span = np.zeros(0)
            return ids, np.zeros((0, 2)), np.zeros((0, 2))
        self.span = np.clip(t - latest[ids], 0.0, p.max_extrapolate_s)
        ts, xy, tl = self._t[ids], self._xy[ids], latest[ids]
        use = np.isfinite(ts) & (ts >= tl[:, None] - p.fit_s)
        cnt = use.sum(axis=1)
        wts = use.astype(float)
        tm = np.nansum(np.where(use, ts, 0.0), axis=1) / cnt
        dt = np.where(use, ts - tm[:, None], 0.0)
        xm = np.nansum(np.where(use[..., None], xy, 0.0), axis=1) / cnt[:, None]
        dx = np.where(use[..., None], xy - xm[:, None, :], 0.0)
        var = (wts * dt * dt).sum(axis=1)
        vel = (dt[..., None] * dx).sum(axis=1) / np.where(var > 0, var, 1.0)[:, None]
        vel[var <= 1e-9] = 0.0
        sp = np.hypot(vel[:, 0], vel[:, 1])
        vel *= np.minimum(1.0, p.max_speed / np.maximum(sp, 1e-12))[:, None]
        span = np.clip(t - tm, 0.0, p.max_extrapolate_s)
        return ids, xm + vel * span[:, None], vel


@dataclass(frozen=True)
class UnidentifiedParams:
    gate_m: float = 0.25
    """A detection joins the nearest track whose last position is within this, m."""
    max_age_s: float = 0.5
    """A track not seen for this long takes no new detection (its slot may be reused);
    it is still reported by `now` as long as `OthersParams.max_age_s` allows (the camera's
    delay may be longer than this), s."""
    tracks: int = MAX_ROBOTS
    """At most this many tracks (unidentified robots) at once."""


class UnidentifiedTracks:
    """Robots vision saw without an id (`soccer/vision/*/unidentified`), as avoidance sees
    them: each frame's detections are associated with tracks by nearest neighbour (within
    `gate_m`, greedy, closest pairs first), a new track for every detection left over; the
    tracks' motion is estimated and extrapolated like any other robot's (`OtherRobots`, a
    slot per track). Units: m, s. No clocks, no I/O."""

    def __init__(self, params: UnidentifiedParams | None = None,
                 others: OthersParams | None = None) -> None:
        self.p = params or UnidentifiedParams()
        if not 1 <= self.p.tracks <= MAX_ROBOTS:
            raise ValueError(f"tracks must be in 1..{MAX_ROBOTS}")
        self.board = OtherRobots(params=others)
        self._last_t = np.full(self.p.tracks, -np.inf)
        self._last_xy = np.zeros((self.p.tracks, 2))

    def add_frame(self, t_capture: float, xy: FloatArray) -> None:
        """One frame's unidentified robots: positions (K, 2) m, taken at t_capture (s)."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        live = (t_capture - self._last_t <= self.p.max_age_s) & (self._last_t < t_capture)
        d = np.hypot(*(pts[:, None, :] - self._last_xy[None, :, :]).transpose(2, 0, 1))
        d = np.where(live[None, :] & (d <= self.p.gate_m), d, np.inf)
        taken = np.full(pts.shape[0], -1)
        used = np.zeros(self.p.tracks, dtype=bool)
        for flat in np.argsort(d, axis=None).tolist():
            i, j = divmod(flat, self.p.tracks)
            if not np.isfinite(d[i, j]):
                break
            if taken[i] < 0 and not used[j]:
                taken[i], used[j] = j, True
        for i in np.flatnonzero(taken < 0).tolist():  # new tracks in free (or the oldest) slots
            free = np.flatnonzero(~used & ~live)
            j = int(free[0]) if free.size else int(np.argmin(np.where(used, np.inf, self._last_t)))
            if used[j]:
                continue  # more robots than tracks: the rest are not followed
            taken[i], used[j] = j, True
            self.board.forget(j)
        for i, j in enumerate(taken.tolist()):
            if j >= 0:
                self._last_t[j], self._last_xy[j] = t_capture, pts[i]
                self.board.add(j, float(pts[i, 0]), float(pts[i, 1]), float(t_capture))

    def now(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(positions (M, 2) at t, velocities (M, 2), extrapolation spans (M,) s)."""
        _, xy, vel = self.board.now(t)
        return xy, vel, self.board.span.copy()
