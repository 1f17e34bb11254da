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

Patterns are data: a `MarkerSpec` holds the sizes, spot angles and distance and the
colour table (id -> spot colours). Two are built in (`PATTERNS`): "project" (the marker
above) and "ssl2010", the SSL standard pattern (ssl-vision
`patterns/teams/standard2010_16.png`: a 50 mm team-colour centre, four 40 mm pink/green
spots 65 mm from it at +-57.4 deg (front) and +-147.4 deg (back), on a 180 mm round
robot). A JSON file with the same fields describes any other (`load_pattern`).
The module-level constants and functions are the project marker's.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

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


class PatternError(ValueError):
    """A marker pattern that cannot be used; the text says why."""


@dataclass(frozen=True)
class MarkerSpec:
    """One marker pattern as data (metres, degrees, colour class indices)."""

    name: str
    center_radius_m: float
    spot_radius_m: float
    spot_distance_m: float
    """Distance from the centre of the centre patch to each spot's centre."""
    spot_angles_deg: tuple[float, ...]
    """Counter-clockwise from the heading, starting with the spot after the widest gap
    (the front one on the left) and going on counter-clockwise; the widest gap between
    neighbours is the front, so the heading follows from the geometry."""
    codes: tuple[tuple[int, ...], ...]
    """codes[k] = the spot colour classes (GREEN / PINK, in spot order) of id k within a
    team; robot id = team index * len(codes) + k (blue first)."""
    plate_size_m: float = PLATE_SIZE_M
    plate_shape: str = "square"
    """"square" (side plate_size_m) or "circle" (diameter plate_size_m)."""

    def __post_init__(self) -> None:
        n = len(self.spot_angles_deg)
        if not 3 <= n <= 8:
            raise PatternError(f"pattern {self.name}: need 3..8 spots, got {n}")
        for k in ("center_radius_m", "spot_radius_m", "spot_distance_m", "plate_size_m"):
            v = getattr(self, k)
            if not (math.isfinite(v) and 0.001 <= v <= 0.5):
                raise PatternError(f"pattern {self.name}: {k} must be 0.001..0.5 m, got {v}")
        if self.plate_shape not in ("square", "circle"):
            raise PatternError(f"pattern {self.name}: plate_shape must be square or circle")
        if self.spot_distance_m < self.center_radius_m + self.spot_radius_m:
            raise PatternError(f"pattern {self.name}: spots overlap the centre patch")
        a = np.radians(np.asarray(self.spot_angles_deg, float))
        gaps = np.mod(np.diff(np.concatenate([a, a[:1]])), 2 * np.pi)
        if abs(float(gaps.sum()) - 2 * np.pi) > 1e-6 or np.any(gaps <= 0):
            raise PatternError(f"pattern {self.name}: spot angles must go round "
                               "counter-clockwise once")
        if int(np.argmax(gaps)) != n - 1 or np.sort(gaps)[-1] - np.sort(gaps)[-2] < 1e-3:
            raise PatternError(f"pattern {self.name}: the widest gap must be the only widest "
                               "and lie between the last spot and the first (the front)")
        if not 1 <= len(self.codes) <= 16:
            raise PatternError(f"pattern {self.name}: 1..16 codes per team (robot ids 0..31)")
        if len(set(self.codes)) != len(self.codes):
            raise PatternError(f"pattern {self.name}: two ids share one code")
        for c in self.codes:
            if len(c) != n or any(v not in SPOT_CLASSES for v in c):
                raise PatternError(f"pattern {self.name}: code {c} must give {n} spot "
                                   "colours, each green or pink")
        object.__setattr__(self, "_lookup", {tuple(c): k for k, c in enumerate(self.codes)})
        table = np.full(1 << n, -1, np.int64)
        for idx, code in enumerate(self.codes):
            table[sum(1 << j for j, v in enumerate(code) if v == PINK)] = idx
        object.__setattr__(self, "code_table", table)

    code_table: NDArray[np.int64] = field(init=False, repr=False, compare=False)
    """code_table[sum(pink_j << j)] = id within a team, or -1: a vectorised decode_id."""

    @property
    def n_spots(self) -> int:
        return len(self.spot_angles_deg)

    @property
    def ids_per_team(self) -> int:
        return len(self.codes)

    @property
    def max_id(self) -> int:
        return 2 * len(self.codes) - 1

    @property
    def min_spot_gap_m(self) -> float:
        """Smallest edge-to-edge gap between neighbouring spots."""
        a = np.radians(np.asarray(self.spot_angles_deg, float))
        gaps = np.mod(np.diff(np.concatenate([a, a[:1]])), 2 * np.pi)
        chord = 2 * self.spot_distance_m * np.sin(gaps.min() / 2)
        return float(chord - 2 * self.spot_radius_m)

    def spot_offsets(self) -> NDArray[np.float64]:
        """(n, 2) spot centres in the marker frame, metres."""
        a = np.radians(np.asarray(self.spot_angles_deg, float))
        return self.spot_distance_m * np.stack([np.cos(a), np.sin(a)], axis=1)

    def template_points(self) -> NDArray[np.float64]:
        """(n + 1, 2): the centre then the spots, marker frame, metres."""
        return np.vstack([np.zeros((1, 2)), self.spot_offsets()])

    def encode_id(self, robot_id: int) -> tuple[int, tuple[int, ...]]:
        """robot id -> (team colour class, spot colour class per spot)."""
        if not 0 <= int(robot_id) <= self.max_id:
            raise ValueError(f"{self.name} marker id must be 0..{self.max_id}, got {robot_id}")
        team, k = divmod(int(robot_id), self.ids_per_team)
        return TEAM_CLASSES[team], tuple(self.codes[k])

    def decode_id(self, team: int, spots: tuple[int, ...] | list[int]) -> int:
        """Inverse of encode_id; ValueError for anything that is not a valid marker."""
        if team not in TEAM_CLASSES or len(spots) != self.n_spots:
            raise ValueError("not a marker")
        k = self._lookup.get(tuple(int(v) for v in spots))  # type: ignore[attr-defined]
        if k is None:
            raise ValueError("spot colours are not a code of this pattern")
        return TEAM_CLASSES.index(team) * self.ids_per_team + int(k)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("code_table", None)
        d["codes"] = ["".join("P" if v == PINK else "G" for v in c) for c in self.codes]
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> MarkerSpec:
        """Fields as in to_dict; codes as strings of G/P (one letter per spot) or lists of
        colour names / class indices."""
        if not isinstance(d, dict):
            raise PatternError("a pattern must be a JSON object")
        try:
            codes = tuple(tuple(_spot_class(v) for v in c) for c in d["codes"])
            return MarkerSpec(
                name=str(d.get("name", "custom")),
                center_radius_m=float(d["center_radius_m"]),
                spot_radius_m=float(d["spot_radius_m"]),
                spot_distance_m=float(d["spot_distance_m"]),
                spot_angles_deg=tuple(float(v) for v in d["spot_angles_deg"]),
                codes=codes,
                plate_size_m=float(d.get("plate_size_m", PLATE_SIZE_M)),
                plate_shape=str(d.get("plate_shape", "square")),
            )
        except KeyError as exc:
            raise PatternError(f"pattern: missing field {exc}") from None
        except (TypeError, ValueError) as exc:
            if isinstance(exc, PatternError):
                raise
            raise PatternError(f"pattern: bad value ({exc})") from None


def _spot_class(v: object) -> int:
    if isinstance(v, str):
        key = v.strip().lower()
        table = {"g": GREEN, "green": GREEN, "p": PINK, "pink": PINK}
        if key not in table:
            raise PatternError(f"spot colour {v!r} is not green/pink (G/P)")
        return table[key]
    if isinstance(v, int) and v in SPOT_CLASSES:
        return v
    raise PatternError(f"spot colour {v!r} is not green/pink (G/P)")


def _codes(spec: str) -> tuple[tuple[int, ...], ...]:
    return tuple(tuple(PINK if ch == "P" else GREEN for ch in c) for c in spec.split())


PROJECT = MarkerSpec(
    name="project", center_radius_m=CENTER_RADIUS_M, spot_radius_m=SPOT_RADIUS_M,
    spot_distance_m=SPOT_DISTANCE_M, spot_angles_deg=SPOT_ANGLES_DEG,
    codes=tuple(tuple(PINK if (k >> b) & 1 else GREEN for b in range(N_SPOTS))
                for k in range(IDS_PER_TEAM)),
    plate_size_m=PLATE_SIZE_M, plate_shape="square",
)
"""The project's marker (module docstring): id bits pink = 1, spot k = bit k."""

_SSL_FRONT_DEG = math.degrees(math.atan2(54.772, 35.0))  # spot at (35, +-54.772) mm: 57.4 deg
SSL2010 = MarkerSpec(
    name="ssl2010", center_radius_m=0.025, spot_radius_m=0.020, spot_distance_m=0.065,
    spot_angles_deg=(_SSL_FRONT_DEG, 180.0 - (90.0 - _SSL_FRONT_DEG),
                     -180.0 + (90.0 - _SSL_FRONT_DEG), -_SSL_FRONT_DEG),
    # ids 0..15 of standard2010_16.png; spots front-left, back-left, back-right, front-right
    codes=_codes("PGPP GGPP GGPG PGPG PPGP GPGP GPGG PPGG GGGG PPPP PGGP GPPG GGGP GPPP "
                 "PGGG PPPG"),
    plate_size_m=0.180, plate_shape="circle",
)
"""The SSL 2010 standard pattern (ssl-vision patterns/teams/standard2010_16.png)."""

PATTERNS: dict[str, MarkerSpec] = {"project": PROJECT, "ssl2010": SSL2010}


def load_pattern(name_or_path: str | Path) -> MarkerSpec:
    """A built-in pattern by name ("project", "ssl2010") or a JSON file of MarkerSpec."""
    key = str(name_or_path)
    if key in PATTERNS:
        return PATTERNS[key]
    p = Path(key)
    if not p.is_file():
        raise PatternError(f"unknown pattern {key!r}: use {', '.join(PATTERNS)} or a JSON file")
    try:
        raw = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PatternError(f"cannot read pattern {p}: {exc}") from None
    try:
        return MarkerSpec.from_dict(raw)
    except PatternError as exc:
        raise PatternError(f"pattern {p}: {exc}") from None
