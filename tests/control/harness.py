"""Test harness: the pure plant (soccer.kernel.robot) + a delay line, as a Zenoh pose source.

It plays robots and camera for a control service under test: subscribes to the
robots' `cmd`, integrates `soccer.kernel.robot.plant_step` in real time, takes a "frame" at
the camera rate (pose + seeded noise, stamped `t_capture`) and publishes each pose
once it is `delay_s` old (stamped `t_sent`), like a slow vision pipeline.
"""

from __future__ import annotations

import collections
import threading
import time
from typing import Any

import numpy as np

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, Pose, decode, encode
from soccer.kernel.robot import RobotParams, initial_state, plant_step


class PlantHarness:
    def __init__(
        self,
        session: Any,
        robot_ids: list[int],
        start: np.ndarray,
        delay_s: float,
        fps: float = 60.0,
        substeps: int = 4,
        seed: int = 7,
        pose_noise: tuple[float, float] = (0.002, 0.01),
    ) -> None:
        self.session = session
        self.ids = list(robot_ids)
        self.slot = {r: i for i, r in enumerate(self.ids)}
        self.delay_s, self.fps, self.substeps = delay_s, fps, substeps
        self.params = RobotParams()
        self.rng = np.random.default_rng(seed)
        self.noise = pose_noise
        self.state = initial_state(np.asarray(start, float).reshape(-1, 3))
        self.wheel_cmd = np.zeros((len(self.ids), 2))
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
            self.wheel_cmd[i] = (c.omega_left, c.omega_right)
            self.cmds[i].append((t_rx, c))

    def cmds_of(self, robot_id: int) -> list[tuple[float, Cmd]]:
        with self._lock:
            return list(self.cmds[self.slot[robot_id]])

    def overload(self) -> dict[str, float]:
        """How late things ran: cmd issue -> applied here (p90, ms), longest plant step (ms).

        On an overloaded machine these grow and closed-loop numbers stop being comparable
        to the offline experiment (which has neither).
        """
        with self._lock:
            lat = [rx - c.t_issue for per in self.cmds for rx, c in per]
        return {
            "cmd_late_p90_ms": float(np.percentile(lat, 90)) * 1e3 if lat else float("nan"),
            "max_step_ms": self.max_step_s * 1e3,
        }

    def pose_of(self, robot_id: int) -> np.ndarray:
        with self._lock:
            return self.state.pose[self.slot[robot_id]].copy()

    def start(self) -> PlantHarness:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        bus.close_quietly(self._subs + self._pubs)

    def _run(self) -> None:
        T = 1.0 / self.fps
        dt = T / self.substeps
        origin = last = time.monotonic()
        k = 0
        frame = 0
        while not self._stop.is_set():
            k += 1
            due = origin + k * dt
            now = time.monotonic()
            if due > now:
                self._stop.wait(due - now)
                now = time.monotonic()
            with self._lock:
                cmd = self.wheel_cmd.copy()
            # integrate the real elapsed time, so plant time stays on the wall clock on a
            # loaded machine (a late step is a longer step, not a burst of steps)
            step_dt = min(max(now - last, 1e-4), 0.05)
            last = now
            self.max_step_s = max(self.max_step_s, step_dt)
            new = plant_step(self.state, cmd, step_dt, self.params, self.rng)
            with self._lock:
                self.state = new
            t_wall = time.time()
            if k % self.substeps == 0:
                self.truth.append((t_wall, new.pose.copy()))
                meas = new.pose.copy()
                meas[:, :2] += self.rng.normal(0.0, self.noise[0], (len(self.ids), 2))
                meas[:, 2] += self.rng.normal(0.0, self.noise[1], len(self.ids))
                meas[:, 2] = np.angle(np.exp(1j * meas[:, 2]))
                self._line.append((t_wall, meas, frame))
                frame += 1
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
