"""Field geometry shared by simbot (walls), the virtual camera, vision and web (422s).

Field frame (docs/architecture.md §2): x along the field, y to the left, metres. The default
field is 4.0 m x 3.2 m (aspect 1.25, the 1280x1024 camera's) placed so that the
paper's scenario, start (0, 0) to goal (2, 2), sits 0.6 m or more from every wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Field:
    x_min: float = -1.0
    x_max: float = 3.0
    y_min: float = -0.6
    y_max: float = 2.6

    @property
    def length(self) -> float:
        return self.x_max - self.x_min

    @property
    def width(self) -> float:
        return self.y_max - self.y_min

    def contains(self, x: ArrayLike, y: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """True where (x, y) lies inside the field shrunk by `margin` metres."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return (
            (x >= self.x_min + margin)
            & (x <= self.x_max - margin)
            & (y >= self.y_min + margin)
            & (y <= self.y_max - margin)
        )

    def clamp(self, xy: NDArray[np.float64], margin: float = 0.0) -> NDArray[np.float64]:
        """Clip an (..., 2) array of positions into the field shrunk by `margin`."""
        out = np.array(xy, dtype=float, copy=True)
        out[..., 0] = np.clip(out[..., 0], self.x_min + margin, self.x_max - margin)
        out[..., 1] = np.clip(out[..., 1], self.y_min + margin, self.y_max - margin)
        return out


FIELD = Field()
ROBOT_RADIUS_M = 0.0375
"""Half the robot's 7.5 cm width: goals must keep the robot inside the walls."""
