"""The detector's data: its parameters, the blobs it finds and what it reports (pure).

Used by soccer/vision/detect.py (the colour detector), soccer/vision/match.py (pattern
matching), soccer/vision/ball.py and soccer/vision/aruco.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class DetectorParams:
    stride: int = 0
    """Coarse-pass pixel step; 0 = from the camera scale (a spot always hits the grid)."""
    min_area_frac: float = 0.4
    max_area_frac: float = 3.0
    """Blob areas accepted, as fractions of the expected area at the camera's scale."""
    min_blob_px: float = 6.0
    """Absolute floor on blob area: colours of smaller blobs are not trusted."""
    spot_dist_tol: float = 0.35
    """Spot distance accepted: SPOT_DISTANCE_M * (1 +- tol)."""
    max_residual_m: float = 0.004
    """RMS residual of the template fit above which a match is rejected."""
    min_gap_margin_deg: float = 10.0
    """The front gap must be this much wider than any other (design: 114 vs 90 deg)."""
    residual_scale_m: float = 0.0015
    """confidence = exp(-(rms / scale)**2)."""
    min_spots_unknown: int = 2
    """A team-colour blob with fewer spots around it is not reported as a robot at all."""
    ball_field_margin_m: float = 0.10
    """A ball farther than this outside the field is clutter, not the ball."""
    second_pass: bool = True
    """Label the surroundings of robots seen without an id again, spot colours opened
    (dim, blurred markers whose spots merged); see ColorDetector.second_pass."""


@dataclass
class Detections:
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(K, 3) x, y (m), theta (rad, (-pi, pi])."""
    confidence: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ball: NDArray[np.float64] | None = None
    """(2,) metres or None."""
    ball_confidence: float = 0.0
    balls: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(B, 3) every plausible ball candidate: x, y (m, at the ball centre's height), score
    (best first); `ball` is the first, a tracker may pick another (soccer/vision/ball.py)."""
    rejected: int = 0
    """Team blobs that did not give a valid marker."""
    unknown_team: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    """(U,) team colour class (marker.BLUE / marker.YELLOW) of robots seen without an id."""
    unknown_poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(U, 3) x, y (m), theta (rad, NaN when the spots do not fix the heading)."""
    unknown_confidence: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ball_uv: NDArray[np.float64] | None = None
    """(2,) pixel of `ball`."""
    robot_uv: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    """(K, 2) pixel of each identified robot's centre patch."""
    unknown_uv: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass
class Blobs:
    cls: NDArray[np.uint8]
    area: NDArray[np.float64]
    uv: NDArray[np.float64]
    """(K, 2) pixel centroids."""
    wh: NDArray[np.float64] | None = None
    """(K, 2) bounding-box width and height, px."""
