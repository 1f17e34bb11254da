"""Every robot's reference trajectory, tabulated for one vectorised lookup per tick (pure).

Used by `soccer.control.loop.ControlLoop`; times in s, poses (x m, y m, theta rad).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from soccer.control import kernels, path_kernel
from soccer.control.reference import Trajectory
from soccer.kernel.kinematics import wrap_angle

FloatArray = NDArray[np.float64]


class RefBank:
    """Every robot's reference, tabulated at plan time for one vectorised lookup per tick.

    `Trajectory.sample_array` is evaluated once per plan on a grid of `dt` (a quarter
    period); a tick then samples all robots with one gather + linear interpolation
    (theta unwrapped on the grid). The grid error is far below the pose noise.

    The tables live in one arena (rows 0-1: a NaN pad for slots without a reference); a
    new plan is appended (amortised O(its length), however many robots there are) and the
    arena is compacted when more than half of it is dead.
    """

    def __init__(self, n: int, dt: float) -> None:
        self.n, self.dt = n, dt
        self.traj: list[Trajectory | None] = [None] * n
        self._valid = np.zeros(n, dtype=bool)
        self._t0 = np.zeros(n)
        self._t_end = np.full(n, np.inf)
        self._k = np.full(n, 2, dtype=np.int64)
        self._off = np.zeros(n, dtype=np.int64)
        self._pose = np.full((max(64, 2), 3), np.nan)
        self._vel = np.zeros((max(64, 2), 2))
        self._used = 2

    def set(self, i: int, traj: Trajectory | None) -> None:
        self.traj[i] = traj
        if traj is None:
            self._valid[i], self._t0[i], self._t_end[i] = False, 0.0, np.inf
            self._k[i], self._off[i] = 2, 0
            return
        t_end = traj.t_end
        k = int(math.ceil(max(t_end - traj.t0, 0.0) / self.dt)) + 2
        p, v = traj.sample_array(traj.t0 + self.dt * np.arange(k))
        p[:, 2] = path_kernel.unwrap(np.ascontiguousarray(p[:, 2]))  # numpy's unwrap
        # the slot's old table is dead before the append: a compaction inside it must not
        # copy that table with the new length (it read past it or broke the copy)
        self._valid[i] = False
        off = self._append(p, v)
        self._valid[i], self._t0[i], self._t_end[i], self._k[i] = True, traj.t0, t_end, k
        self._off[i] = off

    def _append(self, p: FloatArray, v: FloatArray) -> int:
        k = len(p)
        if self._used + k > len(self._pose):
            live = int(self._k[self._valid].sum())
            if self._used > 2 * (live + 2):
                self._compact()
            if self._used + k > len(self._pose):
                cap = max(2 * len(self._pose), self._used + k)
                for name, width in (("_pose", 3), ("_vel", 2)):
                    old = getattr(self, name)
                    grown = np.zeros((cap, width))
                    grown[: self._used] = old[: self._used]
                    setattr(self, name, grown)
        off = self._used
        self._pose[off: off + k] = p
        self._vel[off: off + k] = v
        self._used += k
        return off

    def _compact(self) -> None:
        """Copy the live tables to the front of the arena (after the pad)."""
        pose, vel, at = self._pose.copy(), self._vel.copy(), 2
        for i in np.flatnonzero(self._valid).tolist():
            o, k = int(self._off[i]), int(self._k[i])
            self._pose[at: at + k], self._vel[at: at + k] = pose[o: o + k], vel[o: o + k]
            self._off[i] = at
            at += k
        self._used = at

    def done(self, t: float | FloatArray) -> NDArray[np.bool_]:
        """Slots whose reference has ended by time t (s; scalar or per slot, NaN: no)."""
        return self._valid & (t >= self._t_end)

    def sample(self, t: float | FloatArray) -> tuple[FloatArray, FloatArray]:
        """Poses (N,3) and (v, omega) (N,2) at time(s) t; rows without a reference: NaN / 0
        (compiled: `kernels.ref_sample`, the same as `sample_numpy`)."""
        tt = (np.full(self.n, float(t)) if np.ndim(t) == 0
              else np.ascontiguousarray(t, dtype=float).reshape(self.n))
        return kernels.ref_sample(tt, self._t0, self.dt, self._k, self._off, self._valid,
                                  self._pose, self._vel)

    def tracking_error(self, t_capture: FloatArray, pose: FloatArray, seg_t0: FloatArray,
                       period_s: float) -> FloatArray:
        """|sample(t_capture) - pose| in the plane per slot, m; NaN where t_capture is
        before seg_t0 + period_s (a frame taken before the slot's current reference's
        first sample) and without a reference or pose (`kernels.tracking_error`)."""
        return kernels.tracking_error(t_capture, pose, seg_t0, period_s, self._t0, self.dt,
                                      self._k, self._off, self._valid, self._pose)

    def sample_numpy(self, t: float | FloatArray) -> tuple[FloatArray, FloatArray]:
        """`sample` in numpy (the reference)."""
        u = np.clip((np.asarray(t, dtype=float) - self._t0) / self.dt, 0.0, self._k - 1.0)
        u = np.where(np.isfinite(u), u, 0.0)
        i0 = np.minimum(u.astype(np.int64), self._k - 2)  # u >= 0: truncation is floor
        f = (u - i0)[:, None]
        a = self._off + i0
        p0, v0 = self._pose[a], self._vel[a]
        pose = p0 + f * (self._pose[a + 1] - p0)
        vel = v0 + f * (self._vel[a + 1] - v0)
        pose[:, 2] = wrap_angle(pose[:, 2])
        if not self._valid.all():
            vel[~self._valid] = 0.0  # (pose rows are NaN: the pad)
        return pose, vel
