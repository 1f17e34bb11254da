"""What the control service receives between ticks, written by Zenoh's callback threads.

`PoseBoard` (latest pose per robot, and "this frame is complete" for the frame trigger),
`GoalInbox` (goal changes since the last tick; a live update wins over the late-join query)
and `EstopFlag` (fail-safe merge of the e-stop state). Each validates with the schema module
and counts what it drops; `soccer.control.service` owns the session and reads them once per tick.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import zenoh

from soccer.control.others import OtherRobots
from soccer.kernel.messages import Estop, Goal, MessageError, Pose, decode

log = logging.getLogger(__name__)


M = TypeVar("M", Pose, Goal)


def _decode_for(cls: type[M], robot_id: int, sample: zenoh.Sample) -> M | None:
    """The message of a robot's key, or None (logged) if invalid or for another robot."""
    try:
        msg = decode(cls, sample.payload.to_bytes())
        if msg.robot_id != robot_id:
            raise MessageError(f"{cls.__name__.lower()} for robot {msg.robot_id} on "
                               f"{sample.key_expr}")
    except MessageError as exc:
        log.warning("dropped %s: %s", cls.__name__.lower(), exc)
        return None
    return msg


@dataclass
class PoseBoard:
    """Latest pose per robot slot (ring of one), written by Zenoh callbacks."""

    robot_ids: list[int]
    pose: np.ndarray = field(init=False)
    t_capture: np.ndarray = field(init=False)
    arrival: np.ndarray = field(init=False)
    received: int = 0
    rejected: int = 0
    out_of_order: int = 0

    def __post_init__(self) -> None:
        n = len(self.robot_ids)
        self.pose = np.full((n, 3), np.nan)
        self.t_capture = np.full(n, np.nan)
        self.arrival = np.full(n, -np.inf)
        self.expected = np.zeros(n, dtype=bool)
        self.on_frame: Any = None
        """Called (from the Zenoh thread) when every robot in view has this frame's pose."""
        self._frame_tc = -np.inf
        self._lock = threading.Lock()

    def on_sample(self, slot: int, robot_id: int, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        now = time.monotonic()
        msg = _decode_for(Pose, robot_id, sample)
        if msg is None:
            self.rejected += 1
            return
        with self._lock:
            self.received += 1
            if msg.t_capture < self.t_capture[slot]:
                self.out_of_order += 1
                return
            self.pose[slot] = (msg.x, msg.y, msg.theta)
            self.t_capture[slot] = msg.t_capture
            self.arrival[slot] = now
            complete = False
            if self.on_frame is not None and msg.t_capture > self._frame_tc:
                exp = self.t_capture[self.expected]
                # every robot in view has a pose from this very frame (same t_capture)
                complete = exp.size > 0 and bool((exp == msg.t_capture).all())
                if complete:
                    self._frame_tc = msg.t_capture
        if complete:
            self.on_frame()

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(pose, t_capture, arrival, now): `now` (monotonic) is read under the lock, so
        every arrival in the snapshot is at or before it."""
        with self._lock:
            now = time.monotonic()
            self.expected = now - self.arrival < 0.25  # robots currently in view
            return self.pose.copy(), self.t_capture.copy(), self.arrival.copy(), now


class GoalInbox:
    """Goal changes since the last tick: robot id -> Goal, or None for cleared."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[int, Goal | None] = {}
        self._live_seen: set[int] = set()
        self.rejected = 0

    def on_sample(self, robot_id: int, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            with self._lock:
                self._pending[robot_id] = None
                self._live_seen.add(robot_id)
            return
        goal = _decode_for(Goal, robot_id, sample)
        if goal is None:
            self.rejected += 1
            return
        with self._lock:
            self._pending[robot_id] = goal
            self._live_seen.add(robot_id)

    def offer_fetched(self, goals: dict[int, Goal]) -> None:
        """Goals from the late-join query; a live update received meanwhile wins."""
        with self._lock:
            for rid, g in goals.items():
                if rid not in self._live_seen:
                    self._pending[rid] = g

    def drain(self) -> dict[int, Goal | None]:
        with self._lock:
            out, self._pending = self._pending, {}
            return out


class EstopFlag:
    def __init__(self, wake: threading.Event) -> None:
        self.active = False
        self.reason = ""
        self._wake = wake
        self.changes = 0
        self.live_seen = False

    def on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        try:
            msg = decode(Estop, sample.payload.to_bytes())
        except MessageError as exc:
            log.warning("dropped estop: %s", exc)
            return
        self.live_seen = True
        self._apply(msg)

    def _apply(self, msg: Estop) -> None:
        if msg.active != self.active:
            self.changes += 1
            log.warning("e-stop %s %s", "ACTIVE" if msg.active else "released", msg.reason)
        self.active, self.reason = msg.active, msg.reason
        if msg.active:
            self._wake.set()

    def offer_fetched(self, msgs: list[Estop]) -> None:
        """The e-stop state from the late-join query; a live message received meanwhile wins.
        Any active answer wins over released ones (fail safe)."""
        if self.live_seen or not msgs:
            return
        active = [m for m in msgs if m.active]
        self._apply(active[0] if active else msgs[0])


class OthersInbox:
    """Poses of robots this instance does not drive (for avoidance), written by Zenoh
    callbacks: `on_sample` for `soccer/robot/*/pose`; `add` for any other intake of
    decoded poses (e.g. one detection-frame message per camera)."""

    def __init__(self, ours: set[int]) -> None:
        self.board = OtherRobots(exclude=ours)
        self.ours = set(ours)
        self.received = 0
        self._lock = threading.Lock()

    def on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        try:
            msg = decode(Pose, sample.payload.to_bytes())
        except MessageError:
            return  # ours are counted by PoseBoard; a bad other is just not seen
        if msg.robot_id not in self.ours:
            self.add(msg.robot_id, msg.x, msg.y, msg.t_capture)

    def add(self, robot_id: int, x: float, y: float, t_capture: float) -> None:
        with self._lock:
            self.received += 1
            self.board.add(robot_id, x, y, t_capture)

    def now(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(ids, positions (M, 2) extrapolated to t, velocities (M, 2), extrapolation spans
        (M,) s); see OtherRobots."""
        with self._lock:
            ids, xy, vel = self.board.now(t)
            return ids, xy, vel, self.board.span.copy()
