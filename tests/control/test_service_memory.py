"""The control service's data path on the in-memory bus (no router: the router is not the
point here; tests/control/test_service.py runs the same service over real Zenoh)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from soccer.control.service import ClaimError, ControlService, ControlSettings
from soccer.fabric.bus import keys
from soccer.fabric.memory_bus import MemoryBus
from soccer.kernel.messages import (
    Cmd,
    CmdBatch,
    DetectedRobot,
    DetectionFrame,
    Estop,
    Goal,
    Intent,
    Pose,
    Telemetry,
    UnidentifiedRobots,
    UnknownRobot,
    decode,
    encode,
)
from tests.conftest import wait_until

PERIOD_MS = 200.0  # long: a frame put half a period after a tick is never near the grid's


def _frame(k: int, rids: list[int], t: float | None = None) -> DetectionFrame:
    t = time.time() if t is None else t
    return DetectionFrame(
        camera=0, frame=k, t_capture=t, t_sent=t,
        robots=[DetectedRobot(robot_id=r, x=0.0, y=0.1 * r, theta=0.0, confidence=1.0)
                for r in rids],
    )


def _settings(**kw: object) -> ControlSettings:
    base = dict(robots="0-2", instance="mem", claim_check_s=0.0, goal_fetch_s=0.0,
                period_ms=PERIOD_MS, align=False)
    return ControlSettings(**{**base, **kw})  # type: ignore[arg-type]


@pytest.fixture
def running() -> Iterator[tuple[MemoryBus, ControlService]]:
    bus = MemoryBus()
    for r in range(3):  # goals served to the late joiner by a queryable
        g = encode(Goal(robot_id=r, x=2.0, y=0.1 * r, theta=0.0, max_speed=0.1))
        bus.queryable(keys.goal(r), lambda _sel, r=r, g=g: [(keys.goal(r), g)])
    svc = ControlService(bus, _settings())
    svc.loop.warm_up(time.time())  # as `main` does: no first tick that loads the kernels
    svc.declare()
    stop = threading.Event()
    th = threading.Thread(target=svc.run, args=(stop, 30.0), daemon=True)
    th.start()
    try:
        yield bus, svc
    finally:
        stop.set()
        th.join(10)
        svc.undeclare()


def _batches(bus: MemoryBus) -> list[CmdBatch]:
    return [decode(CmdBatch, p) for k, p in list(bus.sent) if k == keys.cmd_batch("mem")]


def test_a_complete_frame_is_ticked_in_the_receiving_thread(running) -> None:
    bus, svc = running
    bus.put(keys.detections(0), encode(_frame(0, [0, 1, 2])))
    # a grid tick after it: the robots are in view now
    assert wait_until(lambda: bool(svc.board.expected.all()), 5)
    assert wait_until(lambda: time.monotonic() - svc._last_tick > PERIOD_MS / 2e3 + 0.01, 5)
    f = _frame(1, [0, 1, 2, 7])  # robot 7 is another instance's
    bus.put(keys.detections(0), encode(f))
    # the put returned: the batch that used this frame is already out (same thread)
    (b,) = [b for b in _batches(bus) if b.cmds[0].t_capture == f.t_capture]
    assert svc.frame_ticks == 1
    assert [c.robot_id for c in b.cmds] == [0, 1, 2]
    assert all(c.t_issue == b.t_issue and c.t_capture == f.t_capture for c in b.cmds)
    assert all(c.v > 0 for c in b.cmds)  # goals from the late-join query, tracking


def test_cmd_and_telemetry_follow_the_batch(running) -> None:
    bus, svc = running
    bus.put(keys.detections(0), encode(_frame(0, [0, 1, 2])))
    assert wait_until(lambda: svc.ticks >= 2, 5)
    assert svc.outbox is not None and svc.outbox.flush(5)
    sent = list(bus.sent)
    first = next(i for i, (k, _) in enumerate(sent) if k == keys.cmd_batch("mem"))
    batch = decode(CmdBatch, sent[first][1])
    robots = {keys.cmd(r) for r in range(3)} | {keys.telemetry(r) for r in range(3)}
    after = [(k, p) for k, p in sent[first + 1:] if k in robots][:6]
    # the tick's per-robot cmds (the batch's entries, byte for byte) then its telemetry
    assert [k for k, _ in after] == [keys.cmd(r) for r in range(3)] + [
        keys.telemetry(r) for r in range(3)
    ]
    assert [decode(Cmd, p) for _, p in after[:3]] == batch.cmds
    tel = [decode(Telemetry, p) for _, p in after[3:]]
    assert [t.t for t in tel] == [batch.t_issue] * 3
    assert [t.command.v for t in tel] == [c.v for c in batch.cmds]


def test_cmd_and_telemetry_go_out_the_derived_delay_after_the_batch() -> None:
    """`derived_delay_ms`: the per-robot messages of a tick leave that long after its batch
    (off the batch's way to the radio), and every tick's still do."""
    bus = MemoryBus()
    seen: list[tuple[str, float]] = []
    lock = threading.Lock()

    def note(s) -> None:  # type: ignore[no-untyped-def]
        with lock:
            seen.append((s.key, time.monotonic()))

    bus.subscribe(keys.cmd_batch("mem"), note)
    bus.subscribe(keys.cmd(0), note)
    svc = ControlService(bus, _settings(derived_delay_ms=40.0))
    svc.declare()
    try:
        for _ in range(3):
            svc.tick()
        assert svc.outbox is not None and svc.outbox.flush(5)
    finally:
        svc.undeclare()
    batches = [t for k, t in seen if k == keys.cmd_batch("mem")]
    cmds = [t for k, t in seen if k == keys.cmd(0)]
    assert len(batches) == len(cmds) == 3
    assert all(c - b >= 0.040 for b, c in zip(batches, cmds, strict=True))
    with pytest.raises(ValueError, match="derived_delay_ms"):
        _settings(derived_delay_ms=-1.0)


def test_vision_derived_poses_are_skipped_and_a_users_poses_taken(running) -> None:
    bus, svc = running
    t = time.time()
    p = Pose(robot_id=1, x=0.5, y=0.5, theta=0.0, t_capture=t, t_sent=t, camera=0, frame=1,
             confidence=1.0)
    before = svc.board.received
    bus.put(keys.pose(1), encode(p), attachment=keys.DERIVED)
    assert svc.board.received == before
    bus.put(keys.pose(1), encode(p))  # a user's own vision
    assert svc.board.received == before + 1
    pose, tc, _ = svc.board.snapshot(time.monotonic())
    assert pose[1].tolist() == [0.5, 0.5, 0.0] and tc[1] == t


def test_bad_payloads_are_counted_and_lose_nothing(running) -> None:
    bus, svc = running
    bus.put(keys.detections(0), b"{not json")
    bus.put(keys.detections(0), encode(_frame(0, [0]))[:-5])
    bus.put(keys.pose(0), b'{"robot_id": 0}')
    bus.put(keys.goal(1), b"[]")
    bus.put(keys.ESTOP, b"null")
    assert svc.board.rejected == 3 and svc.goals.rejected == 1
    f = _frame(3, [0, 1, 2])
    bus.put(keys.detections(0), encode(f))
    assert wait_until(lambda: any(b.cmds[0].t_capture == f.t_capture for b in _batches(bus)), 5)


def test_estop_zeroes_every_robot_at_once(running) -> None:
    bus, svc = running
    bus.put(keys.detections(0), encode(_frame(0, [0, 1, 2])))
    assert wait_until(lambda: svc.ticks >= 1, 5)
    n = len(_batches(bus))
    bus.put(keys.ESTOP, encode(Estop(active=True, reason="test")))
    # well before the next grid tick (200 ms): the e-stop wakes the loop
    assert wait_until(lambda: svc.estop_ticks >= 1, 0.15)
    b = _batches(bus)[n]
    assert all(c.stop and c.v == 0 and c.omega_left == 0 for c in b.cmds)


def test_a_claimed_robot_refuses_to_start() -> None:
    bus = MemoryBus()
    held = bus.token(keys.claim(2))
    with pytest.raises(ClaimError, match=r"robots \[2\]"):
        ControlService(bus, _settings()).declare()
    held.undeclare()
    svc = ControlService(bus, _settings())
    svc.declare()
    # the service's own token is the runner's (soccer/fabric/runner.py); the claims are its
    assert {keys.claim(r) for r in range(3)} | {keys.claim_holder(r, "mem") for r in range(3)} \
        == bus.alive("soccer/alive/**", 0)
    svc.undeclare()


def test_two_instances_avoid_each_others_robots_from_their_intent() -> None:
    """Issue 12: instance `a` publishes its robots' intent every tick; instance `b` takes
    them as peers (not from their delayed poses) and skips its own; a bad intent is
    dropped and loses nothing."""
    bus = MemoryBus()
    a = ControlService(bus, _settings(robots="0-1", instance="a"))
    b = ControlService(bus, _settings(robots="2-3", instance="b"))
    for s in (a, b):
        s.declare()
    stop = threading.Event()
    ths = [threading.Thread(target=s.run, args=(stop, 30.0), daemon=True) for s in (a, b)]
    for th in ths:
        th.start()
    try:
        bus.put(keys.goal(0), encode(Goal(robot_id=0, x=1.0, y=0.0, theta=0.0)))
        bus.put(keys.intent("x"), b"{not json")
        for k in range(3):
            bus.put(keys.detections(0), encode(_frame(k, [0, 1, 2, 3])))
        assert wait_until(lambda: a.ticks >= 3 and b.ticks >= 3, 10)
        mine = [decode(Intent, p) for k, p in list(bus.sent) if k == keys.intent("a")]
        assert mine and {r.robot_id for r in mine[-1].robots} == {0, 1}
        view = b.peers.now(mine[-1].t)
        assert view.ids.tolist() == [0, 1]
        assert a.peers.now(time.time()).ids.tolist() == [2, 3]  # b's, not its own
    finally:
        stop.set()
        for th in ths:
            th.join(10)
        for s in (a, b):
            s.undeclare()


def test_unidentified_robots_reach_avoidance(running) -> None:
    """Issue 12 item 4: vision's robots without an id are obstacles for avoidance; a bad
    message is dropped and loses nothing."""
    bus, svc = running
    t = time.time()
    bus.put(keys.unidentified(0), b"{not json")
    msg = UnidentifiedRobots(camera=0, frame=1, t_capture=t, t_sent=t,
                             robots=[UnknownRobot(team="yellow", x=1.5, y=0.5)])
    bus.put(keys.unidentified(0), encode(msg))
    ids, xy, _, _ = svc.others.now(t + 0.1)
    assert ids.tolist() == [-1] and np.allclose(xy, [[1.5, 0.5]])
    assert svc.others.unidentified_frames == 1


def test_a_burst_of_goals_is_taken_a_few_per_tick() -> None:
    """22 goals at once are 22 replans: the service takes `goals_per_tick` of them a tick
    (in order of arrival), so no tick grows past the radio's hold and reads as a stall."""

    class _Pub:
        def put(self, _b: bytes, attachment: bytes | None = None) -> None:
            pass

    svc = ControlService(None, _settings(robots="0-21", goals_per_tick=8))
    svc.batch_pub = _Pub()
    svc.board.pose[:] = np.c_[np.zeros(22), 0.1 * np.arange(22), np.zeros(22)]
    svc.board.t_capture[:] = time.time()
    for r in range(22):
        svc.goals.on_goal(r, Goal(robot_id=r, x=1.0, y=0.1 * r, theta=0.0))
    held = []
    for _ in range(4):
        svc.tick()
        held.append(np.flatnonzero(svc.loop.has_goal).tolist())
    assert held == [list(range(8)), list(range(16)), list(range(22)), list(range(22))]
