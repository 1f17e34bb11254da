"""The control service: detections/poses/goals/e-stop in, one `CmdBatch` out per tick.

Thin shell around the pure `soccer.control.loop.ControlLoop`: this module owns the bus
(`soccer.fabric.port.Bus`: Zenoh in production, in memory in tests), the clock and the
schedule. It subscribes to every camera's `soccer/vision/{camera}/detections` (the hot
path: one message per frame) and, for users' own vision, to `soccer/robot/{id}/pose`
(poses vision derives from its frames carry `keys.DERIVED` and are skipped), to
`soccer/robot/{id}/goal` (a DELETE clears the goal) and `soccer/estop`; at start it asks
for the current goals and the e-stop state. The callbacks that decode and store what
arrives are `soccer.control.intake.Intake`'s. It claims each robot with a liveliness token
(`keys.claim(id)`) and refuses to start when a live instance already holds one.
Each tick publishes the `CmdBatch` first; the per-robot `cmd` and `telemetry`, and the
intent for other instances, follow from a worker thread (`soccer.control.outbox`). A tick
takes at most `goals_per_tick` new goals (each is a replan). Ticks follow a drift-free grid
(`soccer.control.schedule`), phase-aligned to the pose arrivals by default; with the frame
trigger a complete frame is ticked at once in the thread that received it. An e-stop
wakes the loop at once and zeroes every robot.
"""

from __future__ import annotations

import collections
import functools
import gc
import logging
import math
import threading
import time
from typing import Any

import numpy as np
import zenoh

from soccer.control.avoid_view import AvoidView, avoid_telemetry
from soccer.control.claims import ClaimError, check_claims, rival_claims
from soccer.control.inbox import EstopFlag, GoalInbox, OthersInbox, PeersInbox, PoseBoard
from soccer.control.intake import Intake
from soccer.control.loop import ControlLoop, TickResult
from soccer.control.outbox import BATCH, Outbox, Sent, cmd_batch
from soccer.control.peers import INTENT, intent_of
from soccer.control.schedule import PhaseAligner, Schedule
from soccer.control.settings import ControlSettings
from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.port import Bus
from soccer.fabric.runner import Run, serve
from soccer.fabric.zenoh_bus import ZenohBus
from soccer.kernel.messages import Estop, Goal, MessageError, decode

log = logging.getLogger(__name__)



class ControlService:
    """Everything `main` runs, reachable for the bench and tests.

    `port` is a `soccer.fabric.port.Bus` (a `zenoh.Session` is wrapped in `ZenohBus`);
    None for a service that only ticks (the bench's in-process tick cost)."""

    def __init__(self, port: Bus | zenoh.Session | None, settings: ControlSettings) -> None:
        self.bus: Bus | None = ZenohBus(port) if isinstance(port, zenoh.Session) else port
        self.settings = settings
        self.instance = settings.instance_name()
        self.robot_ids = settings.robot_ids()
        self.loop = ControlLoop(self.robot_ids, settings.loop_params())
        self.period = settings.period_ms / 1000.0
        self.wake = threading.Event()
        self.board = PoseBoard(self.robot_ids)
        self.goals = GoalInbox()
        self.estop = EstopFlag(self.wake.set)
        self.others = OthersInbox(set(self.robot_ids))
        self.peers = PeersInbox(set(self.robot_ids), self.instance)
        self.intake = Intake(self.board, self.goals, self.estop, self.others, self.peers,
                             avoid=self.loop.avoider is not None,
                             on_complete=self._frame_complete)
        self.intent_pub: Any = None
        self.seq = np.zeros(len(self.robot_ids), dtype=np.int64)
        self.aligner = (
            PhaseAligner(self.period, margin_s=settings.align_margin_ms / 1000.0)
            if settings.align
            else None
        )
        self.frame_trigger = settings.trigger == "frame"
        self.frame_ticks = 0
        self._last_tick = -np.inf
        self.ticks = 0
        self.estop_ticks = 0
        self.max_tick_s = 0.0
        self.cmd_done_s: collections.deque[float] = collections.deque(maxlen=10000)
        self.step_done_s: collections.deque[float] = collections.deque(maxlen=10000)
        self._decls: list[Any] = []
        self._last_arrival = np.full(len(self.robot_ids), -np.inf)
        self._due = -np.inf  # monotonic grid time of the slot being ticked
        self._lock = threading.Lock()  # one tick at a time (main loop or a frame's callback)
        self._slot_ticked = False  # the current grid slot had its (frame-triggered) tick
        self._handled_estop = False
        self._running = False
        self.schedule = Schedule(origin=time.monotonic(), period=self.period)
        self.batch_pub: Any = None
        self.outbox: Outbox | None = None

    # -- set-up ---------------------------------------------------------------------------
    def declare(self) -> None:
        b, st = self.bus, self.settings
        assert b is not None, "declare needs a bus"
        check_claims(b, self.robot_ids, st.claim_check_s)
        for rid in self.robot_ids:
            self._decls.append(b.token(keys.claim(rid)))
            self._decls.append(b.token(keys.claim_holder(rid, self.instance)))
        losing = rival_claims(b, self.robot_ids, self.instance, st.claim_check_s)
        if losing:
            self.undeclare()
            raise ClaimError(
                f"robots {sorted({r for r, _ in losing})} are already claimed by a live control "
                f"instance ({', '.join(sorted({i for _, i in losing}))}, started at the same "
                f"time); pick a disjoint --robots set"
            )
        inp = self.intake
        self._decls.append(b.subscribe(keys.ALL_DETECTIONS, inp.on_detections))
        if self.loop.avoider is not None:  # every per-robot pose: ours and the others'
            self._decls.append(b.subscribe(keys.ALL_POSES, inp.on_any_pose))
            # and the other control instances' intents (their robots' carrots)
            self._decls.append(b.subscribe(keys.ALL_INTENTS, inp.on_intent))
            # and the robots vision saw without an id
            self._decls.append(b.subscribe(keys.ALL_UNIDENTIFIED, inp.on_unidentified))
        else:
            for rid in self.robot_ids:
                self._decls.append(
                    b.subscribe(keys.pose(rid), functools.partial(inp.on_pose, rid))
                )
        for rid in self.robot_ids:
            self._decls.append(b.subscribe(keys.goal(rid), functools.partial(inp.on_goal, rid)))
        self._decls.append(b.subscribe(keys.ESTOP, inp.on_estop))
        self.goals.offer_fetched(self._fetch(keys.ALL_GOALS, Goal, st.goal_fetch_s))
        # the e-stop state too (the web service answers `get` on soccer/estop)
        self.estop.offer_fetched(list(self._fetch(keys.ESTOP, Estop, st.goal_fetch_s).values()))
        self.batch_pub = b.publisher(
            keys.cmd_batch(self.instance), priority="real_time", express=st.cmd_express
        )
        self.cmd_pubs = [b.publisher(keys.cmd(r), priority="real_time") for r in self.robot_ids]
        self.tel_pubs = [b.publisher(keys.telemetry(r)) for r in self.robot_ids]
        self._decls.extend([self.batch_pub, *self.cmd_pubs, *self.tel_pubs])
        if self.loop.avoider is not None:
            self.intent_pub = b.publisher(keys.intent(self.instance), priority="real_time")
            self._decls.append(self.intent_pub)
        self.outbox = Outbox(self.robot_ids, self.instance, self._publish_derived,
                             delay_s=st.derived_delay_ms / 1000.0)

    def _fetch(self, selector: str, cls: type[Any], timeout_s: float) -> dict[Any, Any]:
        """Late-join answers, valid ones only: robot id -> Goal (ours), or key -> Estop."""
        assert self.bus is not None
        out: dict[Any, Any] = {}
        for key, payload in self.bus.query(selector, timeout_s):
            try:
                msg = decode(cls, payload)
            except MessageError as exc:
                log.warning("query %s: %s", selector, exc)
                continue
            if cls is Estop:
                out[key] = msg
            elif msg.robot_id in self.board.slot:
                out[msg.robot_id] = msg
        return out

    def _publish_derived(self, slot: int, kind: str, payload: bytes) -> None:
        """The outbox's put: per-robot `cmd` (marked derived) and `telemetry`."""
        if kind == "cmd":
            self.cmd_pubs[slot].put(payload, attachment=keys.DERIVED)
        else:
            self.tel_pubs[slot].put(payload)

    def undeclare(self) -> None:
        if self.outbox is not None:
            self.outbox.flush()
            self.outbox.close()
            self.outbox = None
        bus.close_quietly(reversed(self._decls))
        self._decls.clear()

    # -- one tick -------------------------------------------------------------------------
    def apply_goals(self) -> None:
        for rid, goal in self.goals.drain(self.settings.goals_per_tick).items():
            if goal is None:
                self.loop.clear_goal(rid)
                log.info("robot %d: goal cleared", rid)
                continue
            self.loop.set_goal(
                rid, (goal.x, goal.y, goal.theta), goal.max_speed, goal.controller
            )
            log.info("robot %d: goal %s", rid, goal.model_dump(exclude_none=True))

    def tick(self) -> TickResult:
        """One tick: the loop step, the `CmdBatch` out, then the rest to the outbox."""
        t = time.time()
        self.apply_goals()
        t_snap = time.monotonic()
        pose, t_capture, arrival = self.board.snapshot(t_snap)
        if self.loop.avoider is not None:
            ids, oxy, ovel, span = self.others.now(t)
            res = self.loop.tick(t, pose, t_capture, self.estop.active, oxy, ovel, span, ids,
                                 self.peers.now(t))
        else:
            res = self.loop.tick(t, pose, t_capture, self.estop.active)
        self.step_done_s.append(time.time() - t)
        batch = cmd_batch(self.instance, t, self.robot_ids, self.seq.tolist(), res, t_capture)
        self.batch_pub.put(BATCH.encode(batch))
        self.cmd_done_s.append(time.time() - t)
        self.seq += 1
        if self.outbox is not None:  # the rest on the outbox's thread, after the batch
            self.outbox.submit(Sent(batch, res if self.settings.telemetry else None,
                                    derive=functools.partial(self._after_batch, self.ticks + 1,
                                                             t, res)))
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
        self.ticks += 1
        return res

    def _after_batch(self, tick_no: int, t: float, res: TickResult) -> AvoidView | None:
        """On the outbox's thread, `derived_delay_ms` after the batch of tick `tick_no`:
        the intent for the other instances (put here) and the avoidance telemetry view,
        from the loop as that tick left it; nothing when a newer tick has run since (it
        sends its own). About 1 ms of Python for 22 robots, kept off the hot path."""
        with self._lock:
            if self.ticks != tick_no:
                return None
            if self.intent_pub is not None:
                self.intent_pub.put(INTENT.encode(intent_of(self.loop, self.instance, t)))
            if self.settings.telemetry and self.loop.avoider is not None:
                return avoid_telemetry(self.loop, res)
        return None

    def _frame_complete(self) -> None:
        if self.frame_trigger:
            self.tick_frame()

    def tick_frame(self) -> None:
        """A frame is complete: tick now, in the receiving thread (no hand-off), unless
        this grid slot already had its tick or the last one was under half a period ago."""
        with self._lock:
            now = time.monotonic()
            if not self._running or self._slot_ticked or now - self._last_tick < self.period / 2:
                return
            self._slot_ticked = True
            self.frame_ticks += 1
            try:
                self._timed_tick(now, self.schedule.next_time)
            except Exception:  # the bus's thread would swallow it: say it, the grid goes on
                log.exception("control: frame-triggered tick failed")
        # (no wake-up: the main loop wakes at the slot's deadline anyway, sees it ticked and
        # moves the grid on; waking it now would take the CPU from the batch's send)

    def _timed_tick(self, now: float, due: float) -> None:
        self._handled_estop = self.estop.active
        self._last_tick = now
        self._due = due
        self.tick()
        self.max_tick_s = max(self.max_tick_s, time.monotonic() - now)

    # -- the loop -------------------------------------------------------------------------
    def run(self, stop: threading.Event, duration_s: float | None = None) -> None:
        start = time.monotonic()
        end = start + duration_s if duration_s is not None else float("inf")
        with self._lock:
            self.schedule = Schedule(origin=start, period=self.period)
            self._running = True
        try:
            self._run(stop, end)
        finally:
            with self._lock:
                self._running = False

    def _run(self, stop: threading.Event, end: float) -> None:
        while not stop.is_set():
            now = time.monotonic()
            if now >= end:
                break
            due = self.schedule.next_time
            if now < due:
                self.wake.wait(min(due - now, end - now))
                self.wake.clear()
                with self._lock:
                    if self.estop.active and not self._handled_estop:
                        # e-stop: zero everyone now, do not wait for the grid
                        self._handled_estop = True
                        self.estop_ticks += 1
                        self.tick()
                    elif self._slot_ticked:  # a frame ticked this slot: on to the next
                        self._slot_ticked = False
                        self.schedule.advance(time.monotonic())
                continue
            with self._lock:  # the grid's tick (the deadline when no frame completed)
                if not self._slot_ticked:
                    self._timed_tick(now, due)
                self._slot_ticked = False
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
          functools.partial(_run, settings), stop=stop, ready=ready, duration_s=duration_s,
          health_file=settings.health_file)


def _run(settings: ControlSettings, run: Run) -> None:
    svc = ControlService(run.session, settings)
    svc.loop.warm_up(time.time())
    svc.board.warm_up()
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
            "p50 %.2f p99 %.2f ms, -> batch put p50 %.2f p99 %.2f ms, poses %d (%d bad) "
            "in %d frames",
            svc.instance, svc.ticks, svc.frame_ticks, svc.schedule.skipped,
            svc.max_tick_s * 1e3,
            *(np.percentile(sd, [50, 99]) if sd.size else (np.nan, np.nan)),
            *(np.percentile(cd, [50, 99]) if cd.size else (np.nan, np.nan)),
            svc.board.received, svc.board.rejected, svc.board.frames,
        )
