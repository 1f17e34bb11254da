"""The robot top marker: geometry and colours, shared by the renderer and the detector.

SSL-Vision style, scaled to a 7.5 cm robot. A 70 mm square dark top plate carries

- a centre patch in the team colour (blue: ids 0..15, yellow: ids 16..31), and
- four spots, each pink (bit = 1) or green (bit = 0), at fixed angles around the
  centre. The two front spots are 114 deg apart, the two back ones 90 deg, the sides
  78 deg: the widest gap between neighbouring spots is always the front, so the
  heading follows from the geometry alone and the colours only carry the id.

id = 16 * team + sum(bit_k << k), k over the spots in SPOT_ANGLES_RAD order
(front-left, back-left, back-right, front-right).

All lengths in metres in the marker frame (x forward = robot heading, y left).
Colours are BGR uint8 under nominal lighting.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

# geometry, metres
PLATE_SIZE_M = 0.070
"""Side of the square dark top plate."""
CENTER_RADIUS_M = 0.010
SPOT_RADIUS_M = 0.008
SPOT_DISTANCE_M = 0.024
"""Distance from the marker centre to each spot's centre."""
SPOT_ANGLES_DEG = (57.0, 135.0, -135.0, -57.0)
"""Front-left, back-left, back-right, front-right; counter-clockwise from heading."""
SPOT_ANGLES_RAD = tuple(math.radians(a) for a in SPOT_ANGLES_DEG)
BALL_RADIUS_M = 0.0215
"""Orange golf ball."""

N_SPOTS = 4
IDS_PER_TEAM = 1 << N_SPOTS
MAX_ID = 2 * IDS_PER_TEAM - 1

# colour classes (index 0 = "nothing of interest")
NONE, BLUE, YELLOW, GREEN, PINK, ORANGE = range(6)
CLASS_NAMES = ("none", "blue", "yellow", "green", "pink", "orange")
TEAM_CLASSES = (BLUE, YELLOW)
SPOT_CLASSES = (GREEN, PINK)

COLORS_BGR: dict[str, tuple[int, int, int]] = {
    "blue": (230, 120, 20),
    "yellow": (20, 215, 235),
    "green": (60, 225, 40),
    "pink": (190, 60, 245),
    "orange": (0, 110, 255),
}
"""Colours of the classes that matter."""

BACKGROUND_BGR: dict[str, tuple[int, int, int]] = {
    "field": (50, 100, 50),
    "plate": (28, 28, 28),
    "line": (225, 225, 225),
}
"""Colours that must classify as NONE (carpet, top plate, field lines)."""


def spot_offsets() -> NDArray[np.float64]:
    """(4, 2) spot centres in the marker frame, metres."""
    a = np.array(SPOT_ANGLES_RAD)
    return SPOT_DISTANCE_M * np.stack([np.cos(a), np.sin(a)], axis=1)


def template_points() -> NDArray[np.float64]:
    """(5, 2): the centre then the four spots, marker frame, metres."""
    return np.vstack([np.zeros((1, 2)), spot_offsets()])


def encode_id(robot_id: int) -> tuple[int, tuple[int, ...]]:
    """robot id -> (team colour class, spot colour class per spot)."""
    if not 0 <= int(robot_id) <= MAX_ID:
        raise ValueError(f"marker id must be 0..{MAX_ID}, got {robot_id}")
    team = TEAM_CLASSES[int(robot_id) // IDS_PER_TEAM]
    pattern = int(robot_id) % IDS_PER_TEAM
    spots = tuple(PINK if (pattern >> k) & 1 else GREEN for k in range(N_SPOTS))
    return team, spots


def decode_id(team: int, spots: tuple[int, ...] | list[int]) -> int:
    """Inverse of encode_id; ValueError for anything that is not a valid marker."""
    if team not in TEAM_CLASSES or len(spots) != N_SPOTS:
        raise ValueError("not a marker")
    pattern = 0
    for k, s in enumerate(spots):
        if s == PINK:
            pattern |= 1 << k
        elif s != GREEN:
            raise ValueError("spot colour is not green or pink")
    return TEAM_CLASSES.index(team) * IDS_PER_TEAM + pattern
