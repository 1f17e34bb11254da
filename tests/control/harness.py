"""Test harness: the pure plant (soccer.kernel.robot) + a delay line, as a Zenoh pose source.

It plays robots and camera for a control service under test: subscribes to the
robots' `cmd`, integrates `soccer.kernel.robot.plant_step` in real time, takes a "frame" at
the camera rate (pose + seeded noise, stamped `t_capture`) and publishes each pose
once it is `delay_s` old (stamped `t_sent`), like a slow vision pipeline.

`PlantHarness` runs the plant (`_Plant`) in its own spawned process with its own Zenoh
session, as a robot and a camera are apart from the host: a stall of the test process (a
long GIL hold by a finaliser, a collection, another thread) then cannot hold back the
robot's reception of commands, its physics or its camera. CI saw such a stall once (the
plant thread 0.6 s without a wake-up, commands received and applied 0.6 s late, a 27 cm
"tracking error"); inside the plant's own process it still integrates all wall time exactly.
"""

from __future__ import annotations

import collections
import multiprocessing
import threading
import time
from multiprocessing.managers import BaseManager
from typing import Any

import numpy as np

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, Pose, decode, encode
from soccer.kernel.robot import RobotParams, initial_state, plant_step


class _Plant:
    """The plant, the camera delay line and the robots' radio end, in one process (the
    harness's child); `endpoint` is the router's."""

    def __init__(
        self,
        endpoint: str,
        robot_ids: list[int],
        start: np.ndarray,
        delay_s: float,
        fps: float = 60.0,
        substeps: int = 4,
        seed: int = 7,
        pose_noise: tuple[float, float] = (0.002, 0.01),
    ) -> None:
        self.session = session = bus.open_session([endpoint])
        self.ids = list(robot_ids)
        self.slot = {r: i for i, r in enumerate(self.ids)}
        self.delay_s, self.fps, self.substeps = delay_s, fps, substeps
        self.params = RobotParams()
        self.rng = np.random.default_rng(seed)
        self.noise = pose_noise
        self.state = initial_state(np.asarray(start, float).reshape(-1, 3))
        # (t_rx, slot, (left, right) rad/s) received and not yet integrated up to
        self._pending: list[tuple[float, int, tuple[float, float]]] = []
        self.cmds: list[list[tuple[float, Cmd]]] = [[] for _ in self.ids]
        self.truth: list[tuple[float, np.ndarray]] = []
        self.max_step_s = 0.0
        self.publishing = threading.Event()
        self.publishing.set()
        self.last_t_capture = np.full(len(self.ids), np.nan)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._line: collections.deque[tuple[float, np.ndarray, int]] = collections.deque()
        self._subs = [
            session.declare_subscriber(keys.cmd(r), lambda s, i=i: self._on_cmd(i, s))
            for i, r in enumerate(self.ids)
        ]
        self._pubs = [session.declare_publisher(keys.pose(r), encoding=bus.JSON) for r in self.ids]
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _on_cmd(self, i: int, sample: Any) -> None:
        c = decode(Cmd, sample.payload.to_bytes())
        t_rx = time.time()
        with self._lock:
            self._pending.append((t_rx, i, (c.omega_left, c.omega_right)))
            self.cmds[i].append((t_rx, c))

    def cmds_of(self, robot_id: int) -> list[tuple[float, Cmd]]:
        with self._lock:
            return list(self.cmds[self.slot[robot_id]])

    def overload(self) -> dict[str, float]:
        """How late things ran: cmd issue -> applied here (p90, ms), and the longest gap
        between the plant thread's wake-ups (ms; the plant integrates it exactly).

        On an overloaded machine these grow and closed-loop numbers stop being comparable
        to the offline experiment (which has neither).
        """
        with self._lock:
            lat = [rx - c.t_issue for per in self.cmds for rx, c in per]
        return {
            "cmd_late_p90_ms": float(np.percentile(lat, 90)) * 1e3 if lat else float("nan"),
            "max_gap_ms": self.max_step_s * 1e3,
        }

    def pose_of(self, robot_id: int) -> np.ndarray:
        with self._lock:
            return self.state.pose[self.slot[robot_id]].copy()

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        bus.close_quietly(self._subs + self._pubs)
        self.session.close()

    def set_publishing(self, on: bool) -> None:
        (self.publishing.set if on else self.publishing.clear)()

    def last_capture(self) -> np.ndarray:
        return self.last_t_capture.copy()

    def truth_count(self) -> int:
        with self._lock:
            return len(self.truth)

    def truth_since(self, k: int) -> list[tuple[float, np.ndarray]]:
        """The true poses (t, (N, 3)) of every frame from the k-th on."""
        with self._lock:
            return list(self.truth[k:])

    def _run(self) -> None:
        """Integrate the plant on the wall clock (time.time, the clock of `t_rx` and the
        stamps): each wake-up integrates all the time since the last one in steps of at
        most 1/(fps*substeps), switching each robot's wheel command exactly at its arrival
        time and taking each frame exactly at its 1/fps boundary. A descheduled harness
        thread therefore still behaves like a physical robot and camera (which are never
        late); the longest gap between wake-ups is kept as `max_gap_ms`."""
        T = 1.0 / self.fps
        dt = T / self.substeps
        t_plant = last_wake = time.time()
        next_frame = t_plant + T
        frame = 0
        wheel = np.zeros((len(self.ids), 2))
        while not self._stop.is_set():
            self._stop.wait(max(0.0, t_plant + dt - time.time()))
            now = time.time()
            self.max_step_s = max(self.max_step_s, now - last_wake)
            last_wake = now
            with self._lock:
                todo = sorted(self._pending)
                self._pending.clear()
            j = 0
            while t_plant < now - 1e-9:
                t_next = min(t_plant + dt, next_frame, now)
                if j < len(todo):
                    t_next = min(t_next, max(todo[j][0], t_plant))
                if t_next > t_plant:
                    new = plant_step(self.state, wheel, t_next - t_plant, self.params, self.rng)
                    with self._lock:
                        self.state = new
                    t_plant = t_next
                while j < len(todo) and todo[j][0] <= t_plant:
                    wheel[todo[j][1]] = todo[j][2]
                    j += 1
                if t_plant >= next_frame - 1e-9:
                    self._take_frame(next_frame, frame)
                    frame += 1
                    next_frame += T
            for _, i, w in todo[j:]:  # arrived after `now` was read: apply from here
                wheel[i] = w
            self._publish_due(time.time())

    def _take_frame(self, t_cap: float, frame: int) -> None:
        pose = self.state.pose
        with self._lock:
            self.truth.append((t_cap, pose.copy()))
        meas = pose.copy()
        meas[:, :2] += self.rng.normal(0.0, self.noise[0], (len(self.ids), 2))
        meas[:, 2] += self.rng.normal(0.0, self.noise[1], len(self.ids))
        meas[:, 2] = np.angle(np.exp(1j * meas[:, 2]))
        self._line.append((t_cap, meas, frame))

    def _publish_due(self, t_wall: float) -> None:
        while self._line and self._line[0][0] + self.delay_s <= t_wall:
            t_cap, meas, fr = self._line.popleft()
            if not self.publishing.is_set():
                continue
            for i, r in enumerate(self.ids):
                self._pubs[i].put(
                    encode(
                        Pose(
                            robot_id=r, x=float(meas[i, 0]), y=float(meas[i, 1]),
                            theta=float(meas[i, 2]), t_capture=t_cap, t_sent=time.time(),
                            camera=0, frame=fr, confidence=1.0,
                        )
                    )
                )
            self.last_t_capture[:] = t_cap


class _Manager(BaseManager):
    pass


_Manager.register("Plant", _Plant)


class _Publishing:
    """`PlantHarness.publishing`: `clear()` stops the camera (frames are dropped), `set()`
    resumes it (an Event's two methods, across the process boundary)."""

    def __init__(self, plant: Any) -> None:
        self._plant = plant

    def set(self) -> None:
        self._plant.set_publishing(True)

    def clear(self) -> None:
        self._plant.set_publishing(False)


class PlantHarness:
    """The plant harness (module doc) in a spawned child process; the same calls as the
    plant itself, each a round trip to the child."""

    def __init__(
        self,
        endpoint: str,
        robot_ids: list[int],
        start: np.ndarray,
        delay_s: float,
        fps: float = 60.0,
        substeps: int = 4,
        seed: int = 7,
        pose_noise: tuple[float, float] = (0.002, 0.01),
    ) -> None:
        # spawn, not fork: the test process holds Zenoh sessions and their threads
        self._mgr = _Manager(ctx=multiprocessing.get_context("spawn"))
        self._mgr.start()
        try:
            self._plant: Any = self._mgr.Plant(  # type: ignore[attr-defined]
                endpoint, list(robot_ids), np.asarray(start, float).reshape(-1, 3),
                float(delay_s), fps, substeps, seed, tuple(pose_noise))
        except BaseException:
            self._mgr.shutdown()
            raise
        self.publishing = _Publishing(self._plant)

    def start(self) -> PlantHarness:
        self._plant.start()
        return self

    def close(self) -> None:
        try:
            self._plant.close()
        finally:
            self._mgr.shutdown()

    def pose_of(self, robot_id: int) -> np.ndarray:
        return np.asarray(self._plant.pose_of(robot_id))

    def cmds_of(self, robot_id: int) -> list[tuple[float, Cmd]]:
        return list(self._plant.cmds_of(robot_id))

    def overload(self) -> dict[str, float]:
        return dict(self._plant.overload())

    def last_capture(self) -> np.ndarray:
        """(N,) t_capture of the last frame published per robot (NaN: none yet)."""
        return np.asarray(self._plant.last_capture())

    def truth_count(self) -> int:
        return int(self._plant.truth_count())

    def truth_since(self, k: int = 0) -> list[tuple[float, np.ndarray]]:
        return list(self._plant.truth_since(k))
