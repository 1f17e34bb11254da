"""The ball is the ball: which orange blob it is, frame by frame (issue 16.4).

Pure: blobs and an explicit time in, a position out.

- `ball_candidates`: orange blobs of the ball's size (the detector's area window) and
  shape (a disc fills ~79 % of its bounding box; clutter and streaks do not), mapped at
  the ball centre's height (soccer/vision/geometry.py `homography_at`), on the field (plus
  a margin), and not on a robot's top plate (a pink spot that looks orange under a
  brightness change lies there); best size match first.
- `BallTracker`: keeps the ball's track and takes, among the candidates, the nearest one
  to the predicted position (a lone candidate is taken as it is: it already passed every
  test above); after `lost_after_s` without a fix it takes the best candidate again.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.field import Field
from soccer.vision import marker
from soccer.vision.geometry import CameraModel

if TYPE_CHECKING:
    from soccer.vision.detections import Blobs

MIN_FILL = 0.5
"""Blob area / bounding-box area below which an orange blob is not a ball (disc: 0.785)."""
MAX_ASPECT = 1.8
"""Bounding-box aspect ratio above which an orange blob is not a ball."""


def ball_candidates(
    model: CameraModel, b: Blobs, expected_area_px: float, robots_xy: NDArray[np.float64],
    robot_radius_m: float, fld: Field | None, margin_m: float = 0.10,
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """(B, 3) x, y (m), size ratio of the plausible balls, best first, and their blob
    indices in `b`."""
    idx = np.flatnonzero(b.cls == marker.ORANGE)
    if not len(idx):
        return np.zeros((0, 3)), idx
    ok = np.ones(len(idx), bool)
    if b.wh is not None and len(b.wh):
        w, h = b.wh[idx, 0], b.wh[idx, 1]
        ok &= b.area[idx] >= MIN_FILL * w * h
        ok &= np.maximum(w, h) <= MAX_ASPECT * np.maximum(np.minimum(w, h), 1.0)
    xy = model.pixel_to_field(b.uv[idx], marker.BALL_RADIUS_M)
    if fld is not None:
        ok &= (xy[:, 0] >= fld.x_min - margin_m) & (xy[:, 0] <= fld.x_max + margin_m)
        ok &= (xy[:, 1] >= fld.y_min - margin_m) & (xy[:, 1] <= fld.y_max + margin_m)
    if len(robots_xy):
        d = np.linalg.norm(xy[:, None] - np.asarray(robots_xy)[None, :, :2], axis=2)
        ok &= d.min(axis=1) > 0.9 * robot_radius_m
    ratio = b.area[idx] / expected_area_px
    order = np.argsort(np.abs(np.log(ratio)), kind="stable")
    order = order[ok[order]]
    return np.column_stack([xy[order], ratio[order]]), idx[order]


class BallTracker:
    """Nearest plausible candidate to the predicted position (explicit time, seconds)."""

    def __init__(self, max_speed_mps: float = 8.0, lost_after_s: float = 0.5) -> None:
        self.max_speed_mps = max_speed_mps
        self.lost_after_s = lost_after_s
        self.xy: NDArray[np.float64] | None = None
        self.v = np.zeros(2)
        self.t = 0.0

    def predict(self, t: float) -> NDArray[np.float64] | None:
        if self.xy is None or t - self.t > self.lost_after_s:
            return None
        return self.xy + self.v * max(t - self.t, 0.0)

    def update(self, candidates: NDArray[np.float64], t: float) -> NDArray[np.float64] | None:
        """The ball among `candidates` ((B, >=2) metres, best first) at time `t`, or None."""
        cand = np.atleast_2d(np.asarray(candidates, float))
        if not len(cand):
            return None
        pred = self.predict(t)
        if pred is None:
            pick = cand[0, :2]
            self.v = np.zeros(2)
        else:
            dt = max(t - self.t, 0.0)
            j = int(np.argmin(np.linalg.norm(cand[:, :2] - pred, axis=1)))
            pick = cand[j, :2]
            if dt > 0 and self.xy is not None:
                v = (pick - self.xy) / dt
                speed = float(np.hypot(*v))
                if speed > self.max_speed_mps:
                    v *= self.max_speed_mps / speed
                self.v = 0.5 * self.v + 0.5 * v
        self.xy = pick.copy()
        self.t = t
        return self.xy.copy()
