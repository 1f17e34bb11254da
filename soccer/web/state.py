"""What the web service knows about the field: pure, thread-safe, time passed in.

Fed by the service module's Zenoh callbacks (`on_*`), read by the HTTP/WebSocket
handlers. No sockets, no clocks: every method that needs "now" takes it as an
argument (`now` = wall-clock seconds, `time.time()`; `mono` = `time.monotonic()`).

Telemetry history is a fixed-size numpy ring buffer per robot (one row per message,
columns `HISTORY_COLUMNS`), so memory stays bounded however long the service runs.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.convert import none_as_nan, pose_list, pose_row
from soccer.kernel.messages import (
    MAX_ROBOTS,
    ROBOT_STATES,
    Ball,
    Estop,
    Feedback,
    Pose2D,
    RadioStats,
    Telemetry,
    Truth,
    UnidentifiedRobots,
)

HISTORY_COLUMNS = (
    "t",  # telemetry stamp, s (wall clock)
    "x", "y", "theta",  # measured pose, m, m, rad
    "ref_x", "ref_y", "ref_theta",  # reference pose, m, m, rad
    "e_x", "e_y", "e_theta", "e_d",  # errors, m, m, rad, m
    "delay",  # s
    "tracking_error",  # m
    "v", "omega",  # commanded body speed m/s, yaw rate rad/s
    "state",  # index into ROBOT_STATES
)  # fmt: skip
_COL = {name: i for i, name in enumerate(HISTORY_COLUMNS)}
_NAN = float("nan")


def is_loopback(host: str) -> bool:
    """True for hosts that only accept local connections (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def telemetry_row(msg: Telemetry) -> NDArray[np.float64]:
    """One history row (HISTORY_COLUMNS order) from a telemetry message; NaN where absent."""
    err = (msg.error.x, msg.error.y, msg.error.theta, msg.error.d) if msg.error else (_NAN,) * 4
    return np.array(
        (
            msg.t,
            *pose_row(msg.measured),
            *pose_row(msg.reference),
            *err,
            none_as_nan(msg.delay),
            none_as_nan(msg.tracking_error),
            msg.command.v,
            msg.command.omega,
            float(ROBOT_STATES.index(msg.state)),
        ),
        dtype=float,
    )


class History:
    """Ring buffer of the last `capacity` telemetry rows of one robot."""

    def __init__(self, capacity: int) -> None:
        self.capacity = max(1, int(capacity))
        self._rows = np.full((self.capacity, len(HISTORY_COLUMNS)), np.nan)
        self._n = 0  # rows ever written

    def append(self, row: NDArray[np.float64]) -> None:
        self._rows[self._n % self.capacity] = row
        self._n += 1

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    def ordered(self) -> NDArray[np.float64]:
        """All stored rows, oldest first (a copy)."""
        n = len(self)
        if self._n <= self.capacity:
            return self._rows[:n].copy()
        start = self._n % self.capacity
        return np.concatenate([self._rows[start:], self._rows[:start]])

    def since(self, t_min: float) -> NDArray[np.float64]:
        rows = self.ordered()
        return rows[rows[:, 0] >= t_min]


def compact_telemetry(msg: Telemetry) -> dict[str, Any]:
    """The WebSocket form of one telemetry message: poses as [x, y, theta] lists."""
    p = pose_list
    return {
        "id": msg.robot_id,
        "t": msg.t,
        "state": msg.state,
        "controller": msg.controller,
        "measured": p(msg.measured),
        "predicted": p(msg.predicted),
        "reference": p(msg.reference),
        "goal": p(msg.goal),
        "error": None if msg.error is None else [msg.error.x, msg.error.y, msg.error.theta,
                                                 msg.error.d],
        "delay": msg.delay,
        "tracking_error": msg.tracking_error,
        "command": [msg.command.v, msg.command.omega, msg.command.omega_left,
                    msg.command.omega_right],
        "avoidance": msg.avoidance,
        "min_gap": msg.min_gap,
        "path": None if msg.path is None else [[x, y] for x, y in msg.path],
    }  # fmt: skip


@dataclass
class RobotView:
    telemetry: Telemetry | None = None
    telemetry_mono: float | None = None
    feedback: Feedback | None = None
    feedback_mono: float | None = None
    version: int = 0  # state version at the last telemetry


@dataclass
class ServiceSeen:
    alive: bool
    since: float  # wall clock of the last change, s


@dataclass
class WebState:
    """Latest view of robots, ball, e-stop and services; bounded history per robot."""

    n_robots: int = 22
    history_s: float = 30.0
    max_rate_hz: float = 120.0
    robots: dict[int, RobotView] = field(default_factory=dict)
    ball: tuple[float, float, float] | None = None  # x m, y m, t_capture s
    ball_source: str | None = None
    unidentified: dict[int, tuple[UnidentifiedRobots, float]] = field(default_factory=dict)
    """Per camera: the latest robots vision saw without an id, and when (monotonic s)."""
    truth_t: float | None = None
    estop: Estop | None = None
    radio: RadioStats | None = None
    services: dict[str, ServiceSeen] = field(default_factory=dict)
    telemetry_count: int = 0
    version: int = 0

    def __post_init__(self) -> None:
        self._lock = threading.RLock()
        self._history: dict[int, History] = {}
        self._capacity = int(math.ceil(self.history_s * self.max_rate_hz))

    # ---- registry ----
    def known(self, robot_id: int) -> bool:
        """Ids 0..n_robots-1 are always known; others once seen on Zenoh."""
        if not 0 <= robot_id < MAX_ROBOTS:
            return False
        with self._lock:
            return robot_id < self.n_robots or robot_id in self.robots

    def known_ids(self) -> list[int]:
        with self._lock:
            return sorted(set(range(min(self.n_robots, MAX_ROBOTS))) | set(self.robots))

    # ---- inputs ----
    def on_telemetry(self, msg: Telemetry, mono: float) -> None:
        with self._lock:
            view = self.robots.setdefault(msg.robot_id, RobotView())
            view.telemetry, view.telemetry_mono = msg, mono
            self.version += 1
            view.version = self.version
            self.telemetry_count += 1
            hist = self._history.get(msg.robot_id)
            if hist is None:
                hist = self._history[msg.robot_id] = History(self._capacity)
            hist.append(telemetry_row(msg))

    def on_feedback(self, msg: Feedback, mono: float) -> None:
        with self._lock:
            view = self.robots.setdefault(msg.robot_id, RobotView())
            view.feedback, view.feedback_mono = msg, mono

    def on_ball(self, msg: Ball) -> None:
        with self._lock:
            self.ball, self.ball_source = (msg.x, msg.y, msg.t_capture), "vision"

    def on_unidentified(self, msg: UnidentifiedRobots, mono: float) -> None:
        with self._lock:
            if len(self.unidentified) < 64 or msg.camera in self.unidentified:
                self.unidentified[msg.camera] = (msg, mono)

    def unidentified_json(self, mono: float, max_age_s: float = 0.5) -> list[dict[str, Any]]:
        """Robots seen without an id in the last `max_age_s` (team, x, y, theta | null)."""
        with self._lock:
            return [{"team": r.team, "x": r.x, "y": r.y, "theta": r.theta}
                    for msg, t in self.unidentified.values() if mono - t <= max_age_s
                    for r in msg.robots]

    def on_truth(self, msg: Truth) -> None:
        with self._lock:
            self.truth_t = msg.t
            if msg.ball is not None and self.ball_source != "vision":
                self.ball, self.ball_source = (msg.ball.x, msg.ball.y, msg.t), "truth"

    def on_estop(self, msg: Estop) -> None:
        """The newest e-stop state wins: an older message (e.g. the echo of our own
        engage arriving after a release) does not overwrite a newer one."""
        with self._lock:
            cur = self.estop
            if cur is not None and cur.t is not None and msg.t is not None and msg.t < cur.t:
                return
            self.estop = msg

    def on_radio_stats(self, msg: RadioStats) -> None:
        with self._lock:
            self.radio = msg

    def on_alive(self, key: str, alive: bool, now: float) -> None:
        """A liveliness token `soccer/alive/{service}/{instance}` appeared or went away."""
        with self._lock:
            self.services[key] = ServiceSeen(alive=alive, since=now)

    # ---- outputs ----
    def changed_since(self, version: int, robot_ids: set[int] | None = None) -> tuple[int, list]:
        """(current version, compact telemetry of robots updated after `version`)."""
        with self._lock:
            out = [
                compact_telemetry(v.telemetry)
                for rid, v in sorted(self.robots.items())
                if v.telemetry is not None
                and v.version > version
                and (robot_ids is None or rid in robot_ids)
            ]
            return self.version, out

    def robot_summary(self, robot_id: int, goal: Pose2D | None, goal_extra: dict[str, Any],
                      now: float) -> dict[str, Any]:  # fmt: skip
        """Latest known facts about one robot (the GET /api/robots/{id} body)."""
        with self._lock:
            view = self.robots.get(robot_id, RobotView())
            tel, fb = view.telemetry, view.feedback
            return {
                "robot_id": robot_id,
                "seen": tel is not None or fb is not None,
                "state": tel.state if tel else None,
                "controller": tel.controller if tel else goal_extra.get("controller"),
                "pose": tel.measured.model_dump() if tel and tel.measured else None,
                "reference": tel.reference.model_dump() if tel and tel.reference else None,
                "goal": None if goal is None else {**goal.model_dump(), **goal_extra},
                "error": tel.error.model_dump() if tel and tel.error else None,
                "tracking_error": tel.tracking_error if tel else None,
                "delay": tel.delay if tel else None,
                "command": tel.command.model_dump() if tel else None,
                "telemetry_age": max(0.0, now - tel.t) if tel else None,
                "link_quality": fb.link_quality if fb else None,
                "battery_v": fb.battery_v if fb else None,
            }

    def history(self, robot_id: int, seconds: float, now: float) -> dict[str, list[Any]]:
        """Columns of the telemetry rows of the last `seconds` (NaN -> None)."""
        with self._lock:
            hist = self._history.get(robot_id)
            rows = hist.since(now - seconds) if hist is not None else np.zeros((0, 16))
        cols: dict[str, list[Any]] = {}
        for name, i in _COL.items():
            col = rows[:, i]
            if name == "state":
                cols[name] = [ROBOT_STATES[int(s)] if np.isfinite(s) else None for s in col]
            else:
                cols[name] = [float(v) if np.isfinite(v) else None for v in col]
        return cols

    def health(self, now: float) -> dict[str, Any]:
        """Services by liveliness, with the age of their latest message where we see one."""
        with self._lock:
            tel_ts = [v.telemetry.t for v in self.robots.values() if v.telemetry]
            delays = [v.telemetry.delay for v in self.robots.values()
                      if v.telemetry and v.telemetry.delay is not None]  # fmt: skip
            fb_ts = [v.feedback.t for v in self.robots.values() if v.feedback]
            lag = {
                "control": max(0.0, now - max(tel_ts)) if tel_ts else None,
                "radio": max(0.0, now - max([*fb_ts, self.radio.t if self.radio else 0.0]))
                if fb_ts or self.radio else None,
                "vision": max(0.0, now - self.ball[2])
                if self.ball and self.ball_source == "vision" else None,
                "simbot": max(0.0, now - self.truth_t) if self.truth_t else None,
            }  # fmt: skip
            services: list[dict[str, Any]] = []
            claims: dict[str, str] = {}
            for key, seen in sorted(self.services.items()):
                parts = key.split("/")
                name = parts[2] if len(parts) > 2 else key
                if name == "control-robot":  # a robot claim, not a service: robot -> holder
                    if seen.alive and len(parts) > 4:
                        claims[parts[3]] = "/".join(parts[4:])
                    continue
                services.append({
                    "key": key,
                    "service": name,
                    "instance": "/".join(parts[3:]) if len(parts) > 3 else "",
                    "alive": seen.alive,
                    "since": seen.since,
                    "lag_s": lag.get(name),
                })  # fmt: skip
            return {
                "services": services,
                "robot_claims": dict(sorted(claims.items(), key=lambda kv: int(kv[0])))
                if all(k.isdigit() for k in claims) else claims,
                "lag_s": lag,
                "pose_delay_s": max(delays) if delays else None,
                "estop": self.estop.active if self.estop else False,
                "telemetry_received": self.telemetry_count,
                "radio_link": self._radio_link(),
            }

    def _radio_link(self) -> dict[str, Any] | None:
        """The link state radio reports in its stats (soccer/radio/stats)."""
        r = self.radio
        if r is None:
            return None
        return {"up": r.link_up, "link": r.link, "send_errors": r.send_errors,
                "error": r.link_error, "t": r.t}

    def ball_json(self) -> dict[str, Any] | None:
        with self._lock:
            if self.ball is None:
                return None
            return {"x": self.ball[0], "y": self.ball[1], "t": self.ball[2],
                    "source": self.ball_source}  # fmt: skip

