"""The control service: poses/goals/e-stop in, `cmd` + `telemetry` out, every period.

Thin shell around the pure `soccer.control.loop.ControlLoop`: this module owns the Zenoh
session, the clock and the schedule. Per robot it subscribes to
`soccer/robot/{id}/pose` (latest value only) and `soccer/robot/{id}/goal` (a DELETE on
the key clears the goal), plus `soccer/estop`; at start it asks for the current goals
(`soccer.fabric.bus.fetch_goals`) and the e-stop state (a `get` on `soccer/estop`). It claims
each robot with a liveliness token (`keys.claim(id)`) and refuses to start when a live
instance already holds one.
Ticks follow a drift-free grid (`soccer.control.schedule`), phase-aligned to the pose
arrivals by default. An e-stop wakes the loop at once and zeroes every robot.
"""

from __future__ import annotations

import collections
import functools
import gc
import logging
import math
import os
import socket
import threading
import time
from typing import Any, Literal

import numpy as np
import zenoh
from pydantic import model_validator

from soccer.control.avoid import AvoidParams
from soccer.control.avoid_view import avoid_telemetry
from soccer.control.inbox import EstopFlag, GoalInbox, OthersInbox, PoseBoard
from soccer.control.loop import ControlLoop, LoopParams, TickResult
from soccer.control.params import loop_params
from soccer.control.schedule import PhaseAligner, Schedule
from soccer.control.supervisor import STATE_NAMES
from soccer.fabric import bus
from soccer.fabric.bus import fetch_goals, keys
from soccer.fabric.config import ServiceSettings
from soccer.fabric.runner import Run, serve
from soccer.kernel.convert import finite_or_none, pose2d
from soccer.kernel.messages import (
    Command,
    Estop,
    PoseError,
    Telemetry,
    cmd_json,
    encode,
)
from soccer.kernel.robot import RobotParams

log = logging.getLogger(__name__)


class ControlSettings(ServiceSettings):
    """`soccer-host control` settings (env `SOCCER_...`, TOML table `[control]`)."""

    robots: str = "0-10"
    """Robot ids: '0-10', '0,3,5-7'."""
    period_ms: float = 1000.0 / 60.0
    """Control period, ms."""
    stale_ms: float = 250.0
    """A pose is stale after the expected delay + this, ms."""
    delay_ms: float = 150.0
    """Expected sensor delay, ms; a pose older than delay_ms + stale_ms is stale."""
    controller: str = "pfc-delay"
    """Default controller (pid, fuzzy, pfc, pfc-delay, kanayama)."""
    actuation_delay_ms: float = 0.0
    """Command issue -> the robot's wheels get it (radio hop, firmware step); the
    delay-aware predictors model it. Measure it on your link (docs/control.md)."""
    goal_tol_m: float = 0.03
    """A robot within this distance of its goal (and heading tolerance) holds, m."""
    goal_tol_deg: float = 10.0
    """Heading tolerance at the goal, degrees."""
    align: bool = True
    """Phase-align ticks to pose arrivals (period unchanged)."""
    trigger: Literal["grid", "frame"] = "frame"
    """`frame` (default): tick as soon as every robot seen in the last 0.25 s has a pose of
    the newest frame (same `t_capture`; one camera), at most one tick per grid slot and at
    least half a period apart; the (aligned) grid time is the deadline, so without complete
    frames (several cameras, lost poses) it runs as `grid`. `grid`: ticks on the (aligned)
    grid only."""
    align_margin_ms: float = 0.5
    """Phase alignment: the target wait of a frame's last pose before the tick, ms."""
    goal_fetch_s: float = 1.0
    """At start, wait this long for the current goals and e-stop state, s."""
    claim_check_s: float = 0.5
    """At start, look this long for live claims on our robots, s."""
    telemetry: bool = True
    """Publish soccer/robot/{id}/telemetry every tick."""
    avoid: Literal["orca", "sample", "none", "off"] = "orca"
    """Avoidance of the other robots (docs/control.md, "Avoidance"): `orca` (default),
    `sample`, `none` (carrots without avoidance), `off` (no carrot: the nominal reference)."""
    avoid_margin_mm: float = 50.0
    """Added to two robot radii between robots of this instance (their tracking error)."""
    avoid_other_margin_mm: float = 50.0
    """The same against robots seen only through their (extrapolated) poses."""
    cmd_express: bool = False
    """Send each cmd at once instead of letting zenoh batch them (see docs/topics.md)."""
    instance: str = ""
    """Instance name; empty -> `<host>-<pid>`."""

    @model_validator(mode="after")
    def _check(self) -> ControlSettings:
        self.robot_ids()
        self.loop_params()
        return self

    def robot_ids(self) -> list[int]:
        return bus.parse_ids(self.robots)

    def loop_params(self) -> LoopParams:
        """The loop's parameters from these settings and the robot model, through the one
        function the experiment and the benches use too (soccer/control/params.py)."""
        try:
            return loop_params(
                RobotParams(),
                period_s=self.period_ms / 1000.0,
                expected_delay_s=self.delay_ms / 1000.0,
                stale_age_s=self.stale_ms / 1000.0,
                goal_tol_m=self.goal_tol_m,
                goal_tol_rad=math.radians(self.goal_tol_deg),
                controller=self.controller,
                actuation_delay_s=self.actuation_delay_ms / 1000.0,
                avoid=None if self.avoid == "off" else AvoidParams(
                    method=self.avoid, margin_m=self.avoid_margin_mm / 1000.0,
                    other_margin_m=self.avoid_other_margin_mm / 1000.0,
                ),
            )
        except ValueError as exc:
            raise ValueError(f"control settings: {exc} (actuation_delay_ms must be in "
                             f"[0, period_ms))") from exc

    def instance_name(self) -> str:
        return self.instance or f"{socket.gethostname()}-{os.getpid()}"


class ClaimError(RuntimeError):
    """Another live control instance already drives one of our robots."""


def check_claims(session: zenoh.Session, robot_ids: list[int], timeout_s: float) -> None:
    """Raise ClaimError if a live control instance already claims one of `robot_ids`."""
    taken: set[int] = set()
    for key in bus.alive_snapshot(session, "soccer/alive/control-robot/*", settle_s=timeout_s):
        try:
            taken.add(int(key.rsplit("/", 1)[1]))
        except ValueError:
            continue
    clash = sorted(taken & set(robot_ids))
    if clash:
        raise ClaimError(
            f"robots {clash} are already claimed by a live control instance "
            f"(liveliness keys soccer/alive/control-robot/<id>); pick a disjoint --robots set"
        )


class ControlService:
    """Everything `main` runs, reachable for the bench and tests."""

    def __init__(self, session: zenoh.Session, settings: ControlSettings) -> None:
        self.session = session
        self.settings = settings
        self.instance = settings.instance_name()
        self.robot_ids = settings.robot_ids()
        self.loop = ControlLoop(self.robot_ids, settings.loop_params())
        self.period = settings.period_ms / 1000.0
        self.wake = threading.Event()
        self.board = PoseBoard(self.robot_ids)
        self.goals = GoalInbox()
        self.estop = EstopFlag(self.wake)
        self.others = OthersInbox(set(self.robot_ids))
        self.seq = np.zeros(len(self.robot_ids), dtype=np.int64)
        self.aligner = (
            PhaseAligner(self.period, margin_s=settings.align_margin_ms / 1000.0)
            if settings.align
            else None
        )
        self.frame_ready = False
        self.frame_ticks = 0
        self._last_tick = -np.inf
        if settings.trigger == "frame":
            self.board.on_frame = self._on_frame
        self.ticks = 0
        self.estop_ticks = 0
        self.max_tick_s = 0.0
        self.cmd_done_s: collections.deque[float] = collections.deque(maxlen=10000)
        self.step_done_s: collections.deque[float] = collections.deque(maxlen=10000)
        self._decls: list[Any] = []
        self._last_arrival = np.full(len(self.robot_ids), -np.inf)
        self._due = -np.inf  # monotonic grid time of the slot being ticked

    # -- set-up ---------------------------------------------------------------------------
    def declare(self) -> None:
        s, st = self.session, self.settings
        check_claims(s, self.robot_ids, st.claim_check_s)
        for rid in self.robot_ids:
            self._decls.append(s.liveliness().declare_token(keys.claim(rid)))
            self._decls.append(
                s.liveliness().declare_token(keys.claim_holder(rid, self.instance))
            )
        self._resolve_simultaneous_claims()
        for slot, rid in enumerate(self.robot_ids):
            self._decls.append(
                s.declare_subscriber(
                    keys.pose(rid), functools.partial(self.board.on_sample, slot, rid)
                )
            )
            self._decls.append(
                s.declare_subscriber(keys.goal(rid), functools.partial(self.goals.on_sample, rid))
            )
        self._decls.append(s.declare_subscriber(keys.ESTOP, self.estop.on_sample))
        if self.loop.avoider is not None:  # every other robot seen, for avoidance
            self._decls.append(s.declare_subscriber(keys.ALL_POSES, self.others.on_sample))
        self.goals.offer_fetched(fetch_goals(s, self.robot_ids, timeout_s=st.goal_fetch_s))
        # the e-stop state too (the web service answers `get` on soccer/estop)
        self.estop.offer_fetched(
            [m for _, m in bus.query(s, keys.ESTOP, Estop, timeout_s=st.goal_fetch_s)]
        )
        self.cmd_pubs = [
            s.declare_publisher(
                keys.cmd(r), encoding=bus.JSON, priority=zenoh.Priority.REAL_TIME,
                express=st.cmd_express,
            )
            for r in self.robot_ids
        ]
        self.tel_pubs = [
            s.declare_publisher(keys.telemetry(r), encoding=bus.JSON, priority=zenoh.Priority.DATA)
            for r in self.robot_ids
        ]
        self._decls.extend(self.cmd_pubs + self.tel_pubs)

    def _resolve_simultaneous_claims(self) -> None:
        """Two instances that passed `check_claims` at the same moment both hold tokens now;
        the holder tokens name them, and the one with the greater name backs off."""
        rivals: set[tuple[int, str]] = set()
        for key in bus.alive_snapshot(
            self.session, "soccer/alive/control-robot/*/*", settle_s=self.settings.claim_check_s
        ):
            parts = key.split("/")
            try:
                rid, inst = int(parts[3]), parts[4]
            except (IndexError, ValueError):
                continue
            if rid in self.robot_ids and inst != self.instance:
                rivals.add((rid, inst))
        losing = sorted(r for r in rivals if r[1] < self.instance)
        if losing:
            self.undeclare()
            raise ClaimError(
                f"robots {sorted({r for r, _ in losing})} are already claimed by a live control "
                f"instance ({', '.join(sorted({i for _, i in losing}))}, started at the same "
                f"time); pick a disjoint --robots set"
            )

    def _on_frame(self) -> None:
        self.frame_ready = True
        self.wake.set()

    def undeclare(self) -> None:
        bus.close_quietly(reversed(self._decls))
        self._decls.clear()

    # -- one tick -------------------------------------------------------------------------
    def apply_goals(self) -> None:
        for rid, goal in self.goals.drain().items():
            if goal is None:
                self.loop.clear_goal(rid)
                log.info("robot %d: goal cleared", rid)
                continue
            self.loop.set_goal(
                rid, (goal.x, goal.y, goal.theta), goal.max_speed, goal.controller
            )
            log.info("robot %d: goal %s", rid, goal.model_dump(exclude_none=True))

    def tick(self) -> TickResult:
        t = time.time()
        self.apply_goals()
        pose, t_capture, arrival, t_snap = self.board.snapshot()
        if self.loop.avoider is not None:
            _, oxy, ovel, span = self.others.now(t)
            res = self.loop.tick(t, pose, t_capture, self.estop.active, oxy, ovel, span)
        else:
            res = self.loop.tick(t, pose, t_capture, self.estop.active)
        self.step_done_s.append(time.time() - t)
        zero = res.decision.zero.tolist()
        wl, wr = res.omega_left.tolist(), res.omega_right.tolist()
        v, w, tcs, seq = res.v.tolist(), res.omega.tolist(), t_capture.tolist(), self.seq.tolist()
        for i, rid in enumerate(self.robot_ids):
            self.cmd_pubs[i].put(
                cmd_json(rid, seq[i], wl[i], wr[i], v[i], w[i], t, tcs[i], zero[i])
            )
        self.seq += 1
        self.cmd_done_s.append(time.time() - t)
        if self.aligner is not None:
            # wait measured against the slot's grid time: a frame-triggered tick comes
            # before it, and the grid (the deadline) must still follow the camera
            ref = max(t_snap, self._due)
            new = arrival > self._last_arrival
            wait = float(np.min(ref - arrival[new])) if new.any() else None
            shift = self.aligner.observe(wait)
            if shift:
                self.schedule.shift(shift)
        self._last_arrival = arrival
        if self.settings.telemetry:
            self.publish_telemetry(res)
        self.ticks += 1
        return res

    def publish_telemetry(self, res: TickResult) -> None:
        d = res.decision
        states = d.state.tolist()
        meas, pred, comp = res.measured.tolist(), res.predicted.tolist(), res.compensated.tolist()
        ref, goal, err = res.reference.tolist(), res.goal.tolist(), res.error.tolist()
        delay, terr = res.delay.tolist(), res.tracking_error.tolist()
        v, w = res.v.tolist(), res.omega.tolist()
        wl, wr = res.omega_left.tolist(), res.omega_right.tolist()
        avoid, gaps, paths = avoid_telemetry(self.loop, res)
        for i, rid in enumerate(self.robot_ids):
            e = err[i]
            self.tel_pubs[i].put(
                encode(
                    Telemetry(
                        robot_id=rid,
                        t=res.t,
                        state=STATE_NAMES[states[i]],  # type: ignore[arg-type]
                        controller=res.controller[i],  # type: ignore[arg-type]
                        measured=pose2d(meas[i]),
                        predicted=pose2d(pred[i]),
                        compensated=pose2d(comp[i]),
                        reference=pose2d(ref[i]),
                        goal=pose2d(goal[i]),
                        error=PoseError(x=e[0], y=e[1], theta=e[2], d=e[3])
                        if all(map(math.isfinite, e))
                        else None,
                        delay=finite_or_none(delay[i]),
                        tracking_error=finite_or_none(terr[i]),
                        command=Command(v=v[i], omega=w[i], omega_left=wl[i], omega_right=wr[i]),
                        instance=self.instance,
                        avoidance=avoid[i],  # type: ignore[arg-type]
                        min_gap=gaps[i],
                        path=paths[i],
                    )
                )
            )

    # -- the loop -------------------------------------------------------------------------
    def run(self, stop: threading.Event, duration_s: float | None = None) -> None:
        start = time.monotonic()
        end = start + duration_s if duration_s is not None else float("inf")
        self.schedule = Schedule(origin=start, period=self.period)
        handled_estop = False
        while not stop.is_set():
            now = time.monotonic()
            if now >= end:
                break
            due = self.schedule.next_time
            if now < due:
                self.wake.wait(min(due - now, end - now))
                self.wake.clear()
                if self.estop.active and not handled_estop:
                    # e-stop: zero everyone now, do not wait for the grid
                    handled_estop = True
                    self.estop_ticks += 1
                    self.tick()
                    continue
                now = time.monotonic()
                if not (self.frame_ready and now - self._last_tick >= self.period / 2):
                    continue
                self.frame_ticks += 1  # frame trigger: this slot's tick, early
            self.frame_ready = False
            handled_estop = self.estop.active
            self._last_tick = now
            self._due = due
            self.tick()
            self.max_tick_s = max(self.max_tick_s, time.monotonic() - now)
            self.schedule.advance(time.monotonic())


def main(
    settings: ControlSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
) -> None:
    """Run the control service until `stop`, SIGINT/SIGTERM or `duration_s`.

    Raises ClaimError (before declaring anything) if one of the robots is already claimed.
    """
    serve(settings.connect, "control", settings.instance_name(),
          functools.partial(_run, settings), stop=stop, ready=ready, duration_s=duration_s)


def _run(settings: ControlSettings, run: Run) -> None:
    svc = ControlService(run.session, settings)
    svc.loop.warm_up(time.time())
    svc.declare()
    run.keep(svc)
    gc.freeze()  # start-up objects out of the collector's way: shorter GC pauses in ticks
    log.info("control %s: period %.2f ms", svc.instance, settings.period_ms)
    run.announce(f"control {svc.instance} ready robots={svc.robot_ids}")
    try:
        svc.run(run.stop, run.remaining() if math.isfinite(run.end) else None)
    finally:
        cd, sd = (np.asarray(x) * 1e3 for x in (svc.cmd_done_s, svc.step_done_s))
        log.info(
            "control %s stopped: %d ticks (%d frame-triggered), %d skipped, max tick %.2f ms, "
            "tick -> step done "
            "p50 %.2f p99 %.2f ms, -> last cmd put p50 %.2f p99 %.2f ms, poses %d (%d bad)",
            svc.instance, svc.ticks, svc.frame_ticks, svc.schedule.skipped,
            svc.max_tick_s * 1e3,
            *(np.percentile(sd, [50, 99]) if sd.size else (np.nan, np.nan)),
            *(np.percentile(cd, [50, 99]) if cd.size else (np.nan, np.nan)),
            svc.board.received, svc.board.rejected,
        )
