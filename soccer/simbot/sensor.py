"""Pure model of the delayed, noisy overhead camera (for the offline experiment).

Frames are exposed at t_capture = k / fps (k integer). Each frame's pose is the true pose
at t_capture plus Gaussian noise (x, y std `noise_xy_m`, theta std `noise_theta_rad`) and
becomes available `delay_s` later (one delay per robot row). Before the first recorded
true pose the robots are taken to have stood at their first recorded pose (the camera
has been running before the experiment starts). No clocks: times are passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.kinematics import interpolate_poses, wrap_angle

FloatArray = NDArray[np.float64]


@dataclass
class SensorModel:
    fps: float
    delay_s: FloatArray  # (N,) sensor response time per robot row
    noise_xy_m: float
    noise_theta_rad: float
    rng: np.random.Generator
    capacity: int = 20000  # true-pose samples kept (a bounded ring)

    def __post_init__(self) -> None:
        self.delay_s = np.asarray(self.delay_s, dtype=float)
        self.n = self.delay_s.size
        self._t = np.full(self.capacity, np.nan)
        self._pose = np.zeros((self.capacity, self.n, 3))
        self._count = 0
        self._noise: dict[int, FloatArray] = {}

    def record(self, t: float, poses: FloatArray) -> None:
        """Store the true poses (N, 3) at time t (times must increase)."""
        i = self._count % self.capacity
        self._t[i] = t
        self._pose[i] = poses
        self._count += 1

    def _true_at(self, tq: FloatArray) -> FloatArray:
        """True poses (N, 3) at per-row times tq (N,), linear interpolation."""
        n = min(self._count, self.capacity)
        start = self._count - n
        idx = (start + np.arange(n)) % self.capacity
        ts = self._t[idx]
        k = np.clip(np.searchsorted(ts, tq, side="right") - 1, 0, n - 1)
        k1 = np.minimum(k + 1, n - 1)
        rows = np.arange(self.n)
        p0 = self._pose[idx[k], rows]
        p1 = self._pose[idx[k1], rows]
        span = ts[k1] - ts[k]
        a = np.where(span > 0, np.clip((tq - ts[k]) / np.where(span > 0, span, 1.0), 0, 1), 0.0)
        return interpolate_poses(p0, p1, a)

    def _frame_noise(self, frames: NDArray[np.int64]) -> FloatArray:
        """Each frame's noise, drawn once per (row, frame) when the row first reads that
        frame: a row's draws follow its own frames only, not which frames rows at other
        delays read. A generator with `standard_normal_rows(mask, shape)` (the offline
        experiment's per-run streams, soccer/tools/experiment.py) draws for those rows
        alone; a plain Generator draws one block for them."""
        out = np.empty((self.n, 3))
        for f in np.unique(frames):
            f = int(f)
            rows = frames == f
            z = self._noise.get(f)
            if z is None:
                z = self._noise[f] = np.full((self.n, 3), np.nan)
                self._noise.pop(f - 400, None)  # keep the cache bounded
            need = rows & np.isnan(z[:, 0])
            if need.any():
                rows_draw = getattr(self.rng, "standard_normal_rows", None)
                d = (rows_draw(need, (3,)) if rows_draw is not None
                     else self.rng.standard_normal((int(need.sum()), 3)))
                d[:, :2] *= self.noise_xy_m
                d[:, 2] *= self.noise_theta_rad
                z[need] = d
            out[rows] = z[rows]
        return out

    def read(self, t: float) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """Latest available measurement at time t: (poses (N, 3), t_capture (N,), frame (N,))."""
        frames = np.floor((t - self.delay_s) * self.fps + 1e-9).astype(np.int64)
        t_cap = frames / self.fps
        pose = self._true_at(t_cap) + self._frame_noise(frames)
        pose[:, 2] = wrap_angle(pose[:, 2])
        return pose, t_cap, frames
