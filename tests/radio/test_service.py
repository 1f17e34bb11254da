"""The radio service in-process on a real router, with the in-memory link as the radio.

`send=cmd` (default) must put a control tick's commands on the link at once, not on the
next fixed tick; `send=tick` keeps the fixed tick. The tick is set to 5 s here, so only
the burst path can explain a packet within the bounded wait.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, CmdBatch, Estop, Feedback, RadioStats
from soccer.radio import codec
from soccer.radio.link import RadioCore
from soccer.radio.service import RadioSettings, main
from soccer.radio.transport import MemoryTransport, UdpTransport, open_link
from soccer.simbot.firmware import FirmwareBank, FirmwareParams
from tests.conftest import free_port
from tests.radio.e2e_helpers import Recorder

pytestmark = pytest.mark.timeout(60)
TICK_MS = {"cmd": 5000.0, "tick": 3000.0}


@pytest.fixture
def radio(router_endpoint: str, request: pytest.FixtureRequest) -> Iterator[MemoryTransport]:
    host_end, robot_end = MemoryTransport.pair(f"svc-{request.node.name}")
    st = RadioSettings(connect=[router_endpoint], robots="0-1", tick_ms=TICK_MS[request.param],
                       send=request.param)
    stop, ready = threading.Event(), threading.Event()
    t = threading.Thread(target=main, args=(st,),
                         kwargs={"stop": stop, "ready": ready, "transport": host_end},
                         daemon=True)
    t.start()
    assert ready.wait(20)
    yield robot_end
    stop.set()
    t.join(10)


def _entries(link: MemoryTransport, timeout_s: float) -> dict[int, codec.WheelEntry]:
    """Every wheel entry of the command packets received within `timeout_s`."""
    got: dict[int, codec.WheelEntry] = {}
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        data = link.recv(max(0.0, end - time.monotonic()))
        if data is None:
            break
        pkt = codec.decode(data)
        if isinstance(pkt, codec.CommandPacket):
            got.update({e.robot_id: e for e in pkt.entries})
            if len(got) == 2:
                break
    return got


def _burst(session: object, t_issue: float) -> None:
    for rid, (wl, wr) in enumerate([(1.0, 2.0), (-3.0, 4.0)]):
        bus.put(session, keys.cmd(rid), Cmd(robot_id=rid, seq=1, omega_left=wl, omega_right=wr,
                                            v=0.0, omega=0.0, t_issue=t_issue, t_capture=None))


def _wait_subscribed(session: object, robot_end: MemoryTransport) -> dict[int, codec.WheelEntry]:
    # the radio's subscriber may still be propagating: resend (bounded) until it answers
    for _ in range(20):
        _burst(session, time.time())
        got = _entries(robot_end, 0.5)
        if got:
            return got
    return {}


@pytest.mark.parametrize("radio", ["cmd"], indirect=True)
def test_a_tick_of_commands_goes_out_at_once(session: object, radio: MemoryTransport) -> None:
    got = _wait_subscribed(session, radio)
    assert set(got) <= {0, 1} and got  # the burst path answered well before the 5 s tick
    _burst(session, time.time())
    got = _entries(radio, 2.0)
    assert set(got) == {0, 1}
    assert (got[0].omega_left, got[0].omega_right) == (1.0, 2.0)
    assert (got[1].omega_left, got[1].omega_right) == (-3.0, 4.0)
    # commands with their own t_issue (two control instances): out after the 2 ms window
    for rid in (0, 1):
        bus.put(session, keys.cmd(rid), Cmd(robot_id=rid, seq=2, omega_left=5.0 + rid,
                                            omega_right=0.0, v=0.0, omega=0.0,
                                            t_issue=time.time(), t_capture=None))
    got = _entries(radio, 2.0)
    assert got and all(e.omega_left in (5.0, 6.0) for e in got.values())
    # an e-stop goes out at once too, flagged for every robot
    bus.put(session, keys.ESTOP, Estop(active=True, reason="test"))
    end = time.monotonic() + 2.0
    estopped = False
    while time.monotonic() < end and not estopped:
        data = radio.recv(max(0.0, end - time.monotonic()))
        pkt = codec.decode(data) if data else None
        estopped = isinstance(pkt, codec.CommandPacket) and pkt.estop_all
    assert estopped


@pytest.mark.parametrize("radio", ["tick"], indirect=True)
def test_tick_mode_waits_for_the_tick(session: object, radio: MemoryTransport) -> None:
    t_ready = time.monotonic()  # the first tick went at start, with nothing to send
    first: float | None = None
    got: dict[int, codec.WheelEntry] = {}
    while first is None and time.monotonic() - t_ready < 10.0:
        _burst(session, time.time())  # a burst every 0.2 s: none may go out before the tick
        data = radio.recv(0.2)
        pkt = codec.decode(data) if data else None
        if isinstance(pkt, codec.CommandPacket) and pkt.entries:
            first = time.monotonic()
            got = {e.robot_id: e for e in pkt.entries}
    assert first is not None and set(got) == {0, 1}
    assert first - t_ready > 2.0  # it waited for the 3 s tick
    # but an e-stop change goes out at once in this mode too, not on the next tick
    t_stop = time.monotonic()
    bus.put(session, keys.ESTOP, Estop(active=True, reason="test"))
    estopped = False
    while not estopped and time.monotonic() - t_stop < 2.5:
        data = radio.recv(0.1)
        pkt = codec.decode(data) if data else None
        estopped = isinstance(pkt, codec.CommandPacket) and pkt.estop_all
    assert estopped and time.monotonic() - t_stop < 2.5


def test_failed_sends_show_in_stats_and_take_the_radio_health_down(
    router_endpoint: str, session: zenoh.Session,
) -> None:
    # issue 13: a loopback-bound socket sending to another host failed with EINVAL, was
    # swallowed, and every health check stayed ok. Here the bind is pinned to loopback and
    # the peer is TEST-NET-3, so every sendto fails with EINVAL (nothing leaves the host).
    alive_key = keys.alive("radio", "linkdown")
    events: list[str] = []
    lock = threading.Lock()

    def on_alive(sample: zenoh.Sample) -> None:
        with lock:
            events.append("up" if sample.kind == zenoh.SampleKind.PUT else "down")

    watch = session.liveliness().declare_subscriber(alive_key, on_alive, history=True)
    stats = Recorder()
    sub = bus.subscribe(session, keys.RADIO_STATS, RadioStats, stats)
    st = RadioSettings(connect=[router_endpoint], robots="0", tick_ms=20.0,
                       link="udp://203.0.113.7:47300?bind=127.0.0.1", instance="linkdown",
                       stats_period_s=0.1)
    stop, ready = threading.Event(), threading.Event()
    t = threading.Thread(target=main, args=(st,), kwargs={"stop": stop, "ready": ready},
                         daemon=True)
    t.start()
    try:
        assert ready.wait(20)
        end = time.monotonic() + 15.0
        down: RadioStats | None = None
        while down is None and time.monotonic() < end:
            bus.put(session, keys.cmd(0), Cmd(robot_id=0, seq=1, omega_left=1.0, omega_right=1.0,
                                              v=0.0, omega=0.0, t_issue=time.time(),
                                              t_capture=None))
            time.sleep(0.05)  # pacing of the command stream, not a wait for a result
            down = next((m for m in stats.snapshot() if not m.link_up), None)
        assert down is not None, stats.snapshot()[-3:]
        assert down.send_errors >= 1 and down.link_errors.get("EINVAL", 0) >= 1
        assert down.link_error is not None and "Invalid argument" in down.link_error
        assert down.link == st.link
        # the liveliness token (what `soccer-host health --service radio` checks) goes away
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            with lock:
                if "down" in events:
                    break
            time.sleep(0.02)
        with lock:
            assert events[:1] == ["up"] and "down" in events, events
        assert bus.alive_tokens(session, alive_key, timeout_s=1.0) == []
    finally:
        stop.set()
        t.join(10)
        sub.undeclare()
        watch.undeclare()


KEY_HEX = "000102030405060708090a0b0c0d0e0f"


def test_a_rebooted_robot_is_heard_again_on_an_authenticated_link(
    router_endpoint: str, session: zenoh.Session,
) -> None:
    # issue 14 item 10: after a reboot a robot counts its feedback from 1 again; on an
    # authenticated link the host ignored it for good (0 of 135 reports published). Real
    # radio service, real UDP; the robot end is the firmware simbot runs, driven here.
    port = free_port(2)
    robot = open_link(f"udp://127.0.0.1:{port}", role="robot")
    assert isinstance(robot, UdpTransport)
    fbs = Recorder()
    sub = bus.subscribe(session, keys.feedback(0), Feedback, fbs)
    st = RadioSettings(connect=[router_endpoint], robots="0", tick_ms=20.0, key_hex=KEY_HEX,
                       link=f"udp://127.0.0.1:{port}", instance="reboot")
    stop, ready = threading.Event(), threading.Event()
    result: dict[str, object] = {}
    t = threading.Thread(target=lambda: result.update(core=main(st, stop=stop, ready=ready)),
                         daemon=True)
    t.start()
    params = FirmwareParams(key=bytes.fromhex(KEY_HEX))

    def pace() -> None:  # control's command stream for robot 0, 50 Hz
        k = 0
        while not stop.wait(0.02):
            k += 1
            bus.put(session, keys.cmd(0), Cmd(robot_id=0, seq=k, omega_left=3.0,
                                              omega_right=-3.0, v=0.0, omega=0.0,
                                              t_issue=time.time(), t_capture=None))

    def serve(bank: FirmwareBank, wire: list[bytes], until: int, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while len(fbs.snapshot()) < until and time.monotonic() < end:
            data = robot.recv(0.05)
            if data is None:
                continue
            for i in bank.on_packet(data, time.monotonic()):
                wire.append(bank.robots[i].feedback(np.array([3.0, -3.0])))
                robot.reply_to_last_peer()
                robot.send(wire[-1])

    pacer = threading.Thread(target=pace, daemon=True)
    try:
        assert ready.wait(20)
        pacer.start()
        before: list[bytes] = []
        # a robot that has been up for hours: its counter is far ahead of 1
        serve(FirmwareBank([0], params, fb_seq_start=1_000_000), before, 20, 20.0)
        n1 = len(fbs.snapshot())
        assert n1 >= 20
        off_until = time.monotonic() + 1.2  # the robot is off for 1.2 s: packets lost
        while time.monotonic() < off_until:
            robot.recv(0.05)
        rebooted = FirmwareBank([0], params)  # power-up: counter from 1, nothing kept
        after: list[bytes] = []
        serve(rebooted, after, n1 + 20, 20.0)
        assert codec.decode(after[0], params.key).seq == 1  # type: ignore[union-attr]
        assert len(fbs.snapshot()) >= n1 + 20, "the rebooted robot's feedback is ignored"
        # now replay every packet recorded before and after the reboot, between two fresh
        # reports (markers; UDP on loopback, one receiver thread and one publisher keep
        # the order): only the second marker may come out after the first
        def marker(w: float) -> None:
            robot.send(rebooted.robots[0].feedback(np.array([w, -w])))
            end = time.monotonic() + 10.0
            while not any(f.omega_left == w for f in fbs.snapshot()):
                assert time.monotonic() < end, f"marker {w} never published"
                robot.recv(0.05)  # the robot hears commands but does not answer them

        marker(5.55)
        for r in before + after:
            robot.send(r)
        marker(7.77)
        got = [f.omega_left for f in fbs.snapshot()]
        assert got[got.index(5.55) + 1:] == [7.77]
    finally:
        stop.set()
        t.join(10)
        pacer.join(5)
        sub.undeclare()
        robot.close()
    core = result["core"]
    assert isinstance(core, RadioCore)
    assert core.replays >= len(before) + len(after) and core.feedback_resyncs == 1


def _batch(t_issue: float, wheels: list[tuple[float, float]]) -> CmdBatch:
    return CmdBatch(instance="a", t_issue=t_issue, cmds=[
        Cmd(robot_id=rid, seq=3, omega_left=wl, omega_right=wr, v=0.0, omega=0.0,
            t_issue=t_issue, t_capture=None)
        for rid, (wl, wr) in enumerate(wheels)
    ])


@pytest.mark.parametrize("radio", ["cmd"], indirect=True)
def test_a_command_batch_goes_out_at_once_and_derived_cmds_are_skipped(
    session: object, radio: MemoryTransport
) -> None:
    assert _wait_subscribed(session, radio)
    bus.put(session, keys.cmd_batch("a"), _batch(time.time(), [(7.0, 8.0), (9.0, 10.0)]))
    got = _entries(radio, 2.0)  # the 5 s tick is far: only the batch explains a packet
    assert {r: (e.omega_left, e.omega_right) for r, e in got.items()} == {
        0: (7.0, 8.0), 1: (9.0, 10.0)}
    # control's per-robot copies (marked derived) must not drive the robots: a pair of
    # them with other wheels, then a batch; nothing of the copies may show up
    t = time.time()
    for rid in (0, 1):
        cmd = Cmd(robot_id=rid, seq=4, omega_left=50.0, omega_right=50.0, v=0.0, omega=0.0,
                  t_issue=t, t_capture=None)
        session.put(keys.cmd(rid), bus.encode(cmd), attachment=keys.DERIVED)  # type: ignore[attr-defined]
    bus.put(session, keys.cmd_batch("a"), _batch(t + 0.001, [(1.0, 1.0), (2.0, 2.0)]))
    seen: list[float] = []
    end = time.monotonic() + 3.0
    while time.monotonic() < end and 2.0 not in seen:
        data = radio.recv(max(0.0, end - time.monotonic()))
        pkt = codec.decode(data) if data else None
        if isinstance(pkt, codec.CommandPacket):
            seen += [e.omega_left for e in pkt.entries]
    assert 2.0 in seen and 50.0 not in seen
