"""What the control service receives between ticks: decoded messages in, state out (pure).

`PoseBoard` (latest pose per robot, and "this frame is complete" for the frame trigger),
`GoalInbox` (goal changes since the last tick; a live update wins over the late-join query)
and `EstopFlag` (fail-safe merge of the e-stop state). They take messages already decoded
by the schema module (`soccer.kernel.messages`: models or their generated structs, which
have the same attributes) and an explicit monotonic time; they know nothing of Zenoh.
`soccer.control.service` decodes the samples, feeds these from the bus's threads (hence
the locks) and reads them once per tick.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from soccer.control.board_kernel import store_frame
from soccer.control.others import OtherRobots, UnidentifiedTracks
from soccer.control.peers import IntentRobotLike, PeerIntents, PeerView
from soccer.kernel.messages import MAX_ROBOTS, Goal

log = logging.getLogger(__name__)

IN_VIEW_S = 0.25
"""A robot whose last pose arrived within this many seconds is in view (frame trigger)."""


class PoseLike(Protocol):
    robot_id: int
    x: float
    y: float
    theta: float
    t_capture: float
    camera: int


class RobotLike(Protocol):
    robot_id: int
    x: float
    y: float
    theta: float


class FrameLike(Protocol):
    camera: int
    t_capture: float

    @property
    def robots(self) -> list[RobotLike]: ...


@dataclass
class _EmptyFrame:
    """A frame with no robots: what `PoseBoard.warm_up` stores."""

    camera: int = 0
    t_capture: float = 0.0
    robots: list[RobotLike] = field(default_factory=list)


class EstopLike(Protocol):
    active: bool
    reason: str


class PoseBoard:
    """Latest pose per robot slot (ring of one), from per-robot poses or whole frames."""

    def __init__(self, robot_ids: list[int]) -> None:
        self.robot_ids = list(robot_ids)
        self.slot = {rid: i for i, rid in enumerate(self.robot_ids)}
        n = len(self.robot_ids)
        self.pose = np.full((n, 3), np.nan)
        self.t_capture = np.full(n, np.nan)
        self.arrival = np.full(n, -np.inf)
        self.camera = np.full(n, -1, dtype=np.int64)
        self.expected = np.zeros(n, dtype=bool)
        self.received = 0
        self.rejected = 0
        self.out_of_order = 0
        self.frames = 0
        self._frame_tc = np.array([-np.inf])  # the last complete frame's t_capture
        self._slot_of = np.full(MAX_ROBOTS, -1, dtype=np.int64)  # robot id -> slot
        for rid, i in self.slot.items():
            if 0 <= rid < MAX_ROBOTS:
                self._slot_of[rid] = i
        self._lock = threading.Lock()

    def reject(self, reason: str) -> None:
        """A sample that did not decode (the service logs it, the board counts it)."""
        with self._lock:
            self.rejected += 1
        log.warning("dropped pose: %s", reason)

    def on_pose(self, robot_id: int, msg: PoseLike, now: float) -> bool:
        """A per-robot pose arrived on `robot_id`'s key at monotonic `now`. Returns True
        when it completes a frame (every robot in view has this frame's pose)."""
        if robot_id not in self.slot or msg.robot_id != robot_id:
            self.reject(f"pose for robot {msg.robot_id} on the key of robot {robot_id}")
            return False
        row = np.array([[robot_id, msg.x, msg.y, msg.theta]], dtype=float)
        return self._store(row, float(msg.t_capture), int(msg.camera), now, False)[0]

    def on_frame(self, frame: FrameLike, now: float) -> bool:
        """A camera's detection frame arrived at monotonic `now`: store the poses of our
        robots in it (others are another instance's). Returns True when the frame is
        complete for this instance: every robot in view is in it or was last seen by this
        camera (a missed detection does not hold the tick up; another camera's robots do)."""
        return self.store_frame(frame, now)[0]

    def store_frame(self, frame: FrameLike, now: float) -> tuple[bool, int]:
        """`on_frame`, and how many of the frame's robots are not this board's. One
        compiled call (soccer/control/board_kernel.py)."""
        rows = np.array([(r.robot_id, r.x, r.y, r.theta) for r in frame.robots],
                        dtype=float).reshape(-1, 4)
        return self._store(rows, float(frame.t_capture), int(frame.camera), now, True)

    def _store(self, rows: np.ndarray, tc: float, cam: int, now: float,
               by_camera: bool) -> tuple[bool, int]:
        """rows (K, 4) of robot id, x, y, theta taken at tc by camera cam into the board
        (soccer/control/board_kernel.py); (complete, rows not ours). by_camera: a whole
        frame of that camera (counted), else one robot's pose."""
        with self._lock:
            self.frames += by_camera
            ours, late, done = store_frame(
                rows, tc, cam, now, self._slot_of, self.pose, self.t_capture, self.arrival,
                self.camera, self.expected, self._frame_tc, by_camera)
            self.received += ours
            self.out_of_order += late
        return bool(done), rows.shape[0] - ours

    def warm_up(self) -> None:
        """Compile (or load) `store_frame` on a scratch board: the first frame is on time."""
        PoseBoard(self.robot_ids[:1] or [0]).on_frame(_EmptyFrame(), 0.0)

    def snapshot(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pose, t_capture, arrival) copies; the robots that arrived within IN_VIEW_S
        of `now` are the ones the next frame must hold to be complete."""
        with self._lock:
            self.expected = now - self.arrival < IN_VIEW_S
            return self.pose.copy(), self.t_capture.copy(), self.arrival.copy()


class GoalInbox:
    """Goal changes since the last tick: robot id -> Goal, or None for cleared."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[int, Goal | None] = {}
        self._live_seen: set[int] = set()
        self.rejected = 0

    def on_goal(self, robot_id: int, goal: Goal | None) -> None:
        """A live goal (None: cleared, a DELETE) on `robot_id`'s key."""
        if goal is not None and goal.robot_id != robot_id:
            self.reject(f"goal for robot {goal.robot_id} on the key of robot {robot_id}")
            return
        with self._lock:
            self._pending[robot_id] = goal
            self._live_seen.add(robot_id)

    def reject(self, reason: str) -> None:
        with self._lock:
            self.rejected += 1
        log.warning("dropped goal: %s", reason)

    def offer_fetched(self, goals: dict[int, Goal]) -> None:
        """Goals from the late-join query; a live update received meanwhile wins."""
        with self._lock:
            for rid, g in goals.items():
                if rid not in self._live_seen:
                    self._pending[rid] = g

    def drain(self, limit: int | None = None) -> dict[int, Goal | None]:
        """The changes since the last drain, in order of arrival; with `limit`, every
        clear but at most `limit` new goals (the rest stay for the next drain)."""
        with self._lock:
            out: dict[int, Goal | None] = self._pending
            if limit is None or sum(g is not None for g in out.values()) <= limit:
                self._pending = {}
                return out
            out = {}
            rest: dict[int, Goal | None] = {}
            for rid, g in self._pending.items():
                if g is None or limit > 0:
                    out[rid] = g
                    limit -= g is not None
                else:
                    rest[rid] = g
            self._pending = rest
            return out


class EstopFlag:
    """The e-stop state; `on_active` runs (from the caller's thread) when it turns on."""

    def __init__(self, on_active: Callable[[], None] = lambda: None) -> None:
        self.active = False
        self.reason = ""
        self._on_active = on_active
        self._lock = threading.Lock()
        self.changes = 0
        self.live_seen = False

    def on_estop(self, msg: EstopLike) -> None:
        """A live e-stop message."""
        with self._lock:
            self.live_seen = True
            self._apply(msg)
        if msg.active:
            self._on_active()

    def _apply(self, msg: EstopLike) -> None:
        if msg.active != self.active:
            self.changes += 1
            log.warning("e-stop %s %s", "ACTIVE" if msg.active else "released", msg.reason)
        self.active, self.reason = msg.active, msg.reason

    def offer_fetched(self, msgs: list[EstopLike]) -> None:
        """The e-stop state from the late-join query; a live message received meanwhile wins.
        Any active answer wins over released ones (fail safe)."""
        with self._lock:
            if self.live_seen or not msgs:
                return
            active = [m for m in msgs if m.active]
            msg = active[0] if active else msgs[0]
            self._apply(msg)
        if msg.active:
            self._on_active()


class OthersInbox:
    """Poses of robots this instance does not drive (for avoidance): `add` decoded poses
    from any intake (detection frames, per-robot pose topics), `add_unidentified` the
    robots vision saw without an id, from the bus's threads; `now` at the tick
    (soccer/control/others.py)."""

    def __init__(self, ours: set[int]) -> None:
        self.board = OtherRobots(exclude=ours)
        self.unidentified = UnidentifiedTracks()
        self.received = 0
        self.unidentified_frames = 0
        self._lock = threading.Lock()

    def add_unidentified(self, t_capture: float, xy: np.ndarray) -> None:
        """One frame's robots without an id: positions (K, 2) m at t_capture (s)."""
        with self._lock:
            self.unidentified_frames += 1
            self.unidentified.add_frame(t_capture, xy)

    def add(self, robot_id: int, x: float, y: float, t_capture: float) -> None:
        with self._lock:
            self.received += 1
            self.board.add(robot_id, x, y, t_capture)

    def now(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(ids, positions (M, 2) extrapolated to t, velocities (M, 2), extrapolation spans
        (M,) s); see OtherRobots."""
        if not (self.received or self.unidentified_frames):  # nothing seen yet: cheap
            return (np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2)),
                    np.zeros(0))
        with self._lock:
            ids, xy, vel = self.board.now(t)
            span = self.board.span.copy()
            uxy, uvel, uspan = self.unidentified.now(t)
        if uxy.shape[0] == 0:
            return ids, xy, vel, span
        # unidentified robots have no id: -1 (never one of another instance's robots)
        return (np.concatenate([ids, np.full(uxy.shape[0], -1, dtype=ids.dtype)]),
                np.concatenate([xy, uxy]), np.concatenate([vel, uvel]),
                np.concatenate([span, uspan]))


class PeersInbox:
    """Intents of other control instances (soccer/control/peers.py): `add` decoded
    `Intent`s from the bus's threads (our own instance's are skipped), `now` at the tick."""

    def __init__(self, ours: set[int], instance: str) -> None:
        self.board = PeerIntents(exclude=ours)
        self.instance = instance
        self._lock = threading.Lock()

    def add(self, instance: str, t: float, robots: list[IntentRobotLike]) -> None:
        if instance == self.instance:
            return
        with self._lock:
            self.board.add(t, robots)

    @property
    def received(self) -> int:
        return self.board.received

    def now(self, t: float) -> PeerView:
        with self._lock:
            return self.board.now(t)
