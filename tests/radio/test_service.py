"""The radio service in-process on a real router, with the in-memory link as the radio.

`send=cmd` (default) must put a control tick's commands on the link at once, not on the
next fixed tick; `send=tick` keeps the fixed tick. The tick is set to 5 s here, so only
the burst path can explain a packet within the bounded wait.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, CmdBatch, Estop
from soccer.radio import codec
from soccer.radio.service import RadioSettings, main
from soccer.radio.transport import MemoryTransport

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
