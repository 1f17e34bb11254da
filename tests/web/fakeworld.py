"""A stand-in for control + simbot, for web tests before (or without) the real services.

Publishes real Telemetry over real Zenoh for a few robots that drive straight to their
goals (received from the web's GoalServer, or fetched on start) and stop on e-stop.
Not a physics model: just enough motion for the dashboard and the API to show.
"""

from __future__ import annotations

import math
import threading
import time

import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import fetch_goals, keys
from soccer.kernel.messages import Ball, Command, Estop, Goal, Pose2D, PoseError, Telemetry


class FakeWorld:
    def __init__(
        self,
        connect: list[str],
        ids: tuple[int, ...] = (0, 1, 2),
        rate_hz: float = 30.0,
        speed: float = 0.6,
    ) -> None:
        self.session = bus.open_session(connect)
        self.ids = ids
        self.rate_hz = rate_hz
        self.speed = speed
        self.poses = {i: [0.2 + 0.4 * i, 0.3 * i, 0.0] for i in ids}
        self.goals: dict[int, Goal] = {}
        self.estop = False
        self.goal_msgs: list[Goal] = []
        self.estop_msgs: list[Estop] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._subs = [
            self.session.declare_subscriber(keys.ALL_GOALS, self._on_goal),
            bus.subscribe(self.session, keys.ESTOP, Estop, self._on_estop),
        ]
        self._tokens = [
            self.session.liveliness().declare_token(keys.alive(s, "fake"))
            for s in ("control", "simbot")
        ]
        self.goals.update({k: v for k, v in fetch_goals(self.session, list(ids), 1.0).items()})
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _on_goal(self, sample: zenoh.Sample) -> None:
        rid = keys.robot_id_of(str(sample.key_expr))
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self.goals.pop(rid, None)
                return
            g = Goal.model_validate_json(sample.payload.to_bytes())
            self.goals[rid] = g
            self.goal_msgs.append(g)

    def _on_estop(self, _key: str, msg: Estop) -> None:
        with self._lock:
            self.estop = msg.active
            self.estop_msgs.append(msg)

    def start(self) -> FakeWorld:
        self._thread.start()
        return self

    def _run(self) -> None:
        dt = 1.0 / self.rate_hz
        k = 0
        while not self._stop.wait(dt):
            k += 1
            now = time.time()
            with self._lock:
                goals, estop = dict(self.goals), self.estop
            for rid in self.ids:
                self._step(rid, goals.get(rid), estop, now, dt)
            bus.put(
                self.session,
                keys.BALL,
                Ball(
                    x=1.0 + 0.3 * math.sin(k / 40),
                    y=1.0,
                    t_capture=now,
                    t_sent=now,
                    camera=0,
                    frame=k,
                ),
            )

    def _step(self, rid: int, goal: Goal | None, estop: bool, now: float, dt: float) -> None:
        p = self.poses[rid]
        v = omega = 0.0
        ref = None
        if estop:
            state = "estop"
        elif goal is None:
            state = "idle"
        else:
            dx, dy = goal.x - p[0], goal.y - p[1]
            dist = math.hypot(dx, dy)
            if dist < 0.01:
                state = "holding"
                p[2] = goal.theta
            else:
                state = "tracking"
                step = min(dist, self.speed * dt)
                heading = math.atan2(dy, dx)
                v = step / dt
                omega = (heading - p[2]) / dt
                p[0] += step * math.cos(heading)
                p[1] += step * math.sin(heading)
                p[2] = heading
                look = min(dist, 0.1)
                ref = Pose2D(
                    x=p[0] + look * math.cos(heading),
                    y=p[1] + look * math.sin(heading),
                    theta=heading,
                )
        err = None
        te = None
        if ref is not None:
            ex, ey = ref.x - p[0], ref.y - p[1]
            err = PoseError(x=ex, y=ey, theta=0.0, d=ex * math.cos(p[2]) + ey * math.sin(p[2]))
            te = math.hypot(ex, ey)
        tel = Telemetry(
            robot_id=rid,
            t=now,
            state=state,
            controller=(goal.controller if goal and goal.controller else "pfc-delay"),
            measured=Pose2D(x=p[0], y=p[1], theta=math.remainder(p[2], 2 * math.pi)),
            reference=ref,
            goal=None if goal is None else Pose2D(x=goal.x, y=goal.y, theta=goal.theta),
            error=err,
            delay=0.15,
            tracking_error=te,
            command=Command(v=v, omega=omega, omega_left=v / 0.02, omega_right=v / 0.02),
            instance="fake",
        )
        bus.put(self.session, keys.telemetry(rid), tel)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5)
        bus.close_quietly([*self._subs, *self._tokens])
        self.session.close()
