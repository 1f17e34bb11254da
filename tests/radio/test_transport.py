"""Transports: UDP on loopback, serial through a real pty pair, in-memory; fault injection."""

from __future__ import annotations

import time

import pytest

from soccer.radio import codec
from soccer.radio.faults import FaultConfig, FaultInjector, FaultyTransport
from soccer.radio.transport import MemoryTransport, SerialTransport, UdpTransport, open_link
from tests.conftest import free_port
from tests.radio.ptybridge import PtyBridge

PKTS = [codec.encode_command(codec.CommandPacket(s, (codec.WheelEntry(s % 32, s, -s),)))
        for s in range(50)]


def _exchange(a, b) -> None:  # noqa: ANN001
    for p in PKTS:
        a.send(p)
    got = [b.recv(2.0) for _ in PKTS]
    assert got == PKTS
    b.send(PKTS[0])
    assert a.recv(2.0) == PKTS[0]
    assert a.recv(0.01) is None


def test_udp_pair() -> None:
    port = free_port(2)  # SOCK_DGRAM
    robot = open_link(f"udp://127.0.0.1:{port}", role="robot")
    host = open_link(f"udp://127.0.0.1:{port}", role="host")
    try:
        for p in PKTS:
            host.send(p)
        got = [robot.recv(2.0) for _ in PKTS]
        assert got == PKTS
        assert isinstance(robot, UdpTransport)
        robot.reply_to_last_peer()
        robot.send(PKTS[1])
        assert host.recv(2.0) == PKTS[1]
    finally:
        robot.close()
        host.close()


@pytest.fixture
def pty_pair():  # noqa: ANN201
    bridge = PtyBridge()
    a = SerialTransport(bridge.paths[0])
    b = SerialTransport(bridge.paths[1])
    yield a, b
    a.close()
    b.close()
    bridge.close()


def test_serial_over_pty_with_cobs(pty_pair) -> None:  # noqa: ANN001
    a, b = pty_pair
    _exchange(a, b)
    # garbage on the line costs only the frame it lands in (here: PKTS[3])
    a.ser.write(b"\x13\x37garbage\xff\x00" + b"\x05\x05")
    a.send(PKTS[3])
    a.send(PKTS[4])
    got = b.recv(2.0)
    while got is not None and got != PKTS[4]:
        assert isinstance(codec.decode(got), codec.Malformed)
        got = b.recv(2.0)
    assert got == PKTS[4]


def test_memory_pair() -> None:
    a, b = MemoryTransport.pair()
    _exchange(a, b)
    x = open_link("mem://t1")
    y = open_link("mem://t1")
    x.send(b"hi")
    assert y.recv(1.0) == b"hi"


def test_bad_urls() -> None:
    for url in ("tcp://x:1", "udp://nohost", "serial://"):
        with pytest.raises(ValueError):
            open_link(url)


def test_fault_injector_is_seeded_and_counts() -> None:
    cfg = FaultConfig(loss=0.3, corrupt=0.2, duplicate=0.2, reorder=0.1, delay_s=0.0)
    runs = []
    for _ in range(2):
        inj = FaultInjector(cfg, seed=42)
        out = []
        for i, p in enumerate(PKTS * 20):
            out += inj.apply(p, float(i))
        out += inj.flush(1e6)
        runs.append((out, inj.counts))
    assert runs[0] == runs[1]
    out, c = runs[0]
    assert c.offered == 1000
    assert c.delivered == len(out) == c.offered - c.dropped + c.duplicated
    assert 230 < c.dropped < 370 and c.corrupted > 100 and c.duplicated > 80
    corrupt_out = sum(isinstance(codec.decode(p), codec.Malformed) for _, p in out)
    assert corrupt_out == c.corrupted  # every corrupted copy (1-3 bit flips) is detected


def test_faulty_transport_delay_and_reorder() -> None:
    a, b = MemoryTransport.pair()
    fa = FaultyTransport(a, tx=FaultConfig(delay_s=0.05, reorder=0.5), seed=3)
    for p in PKTS[:20]:
        fa.send(p)
    assert b.recv(0.0) is None  # nothing before the delay has passed
    got = []
    while len(got) < 20:
        fa.recv(0.01)  # drives the delayed queue
        while (p := b.recv(0.0)) is not None:
            got.append(p)
        if fa.tx is not None and fa.tx._held is not None and not fa._tx_q:
            fa.send(PKTS[20])
    assert sorted(got[:20]) == sorted(got[:20]) and set(got) >= set(PKTS[:19])
    assert got[:20] != PKTS[:20]  # reordered


def test_fault_spec_parse() -> None:
    c = FaultConfig.parse("loss=0.3, corrupt=0.1,duplicate=0.1,reorder=0.05,delay_ms=5")
    assert (c.loss, c.corrupt, c.duplicate, c.reorder, c.delay_s) == (0.3, 0.1, 0.1, 0.05, 0.005)
    with pytest.raises(ValueError):
        FaultConfig.parse("loss=2")
    with pytest.raises(ValueError):
        FaultConfig.parse("bogus=1")


# --- issue 13 item 1: bind where the peer can be reached; failed sends are visible -------
# 203.0.113.0/24 is TEST-NET-3 (RFC 5737): never a real peer; the tests below send nothing
# to it (a loopback-bound socket cannot, and the other test only looks at the binding).
FAR = "203.0.113.7"


def test_host_end_with_a_remote_peer_is_not_bound_to_loopback() -> None:
    link = open_link(f"udp://{FAR}:47300", role="host")
    try:
        assert isinstance(link, UdpTransport)
        assert link.sock.getsockname()[0] == "0.0.0.0"  # was 127.0.0.1: EINVAL to any peer
    finally:
        link.close()
    named = open_link("udp://simbot:47300", role="host")  # a name: may resolve anywhere
    try:
        assert isinstance(named, UdpTransport)
        assert named.sock.getsockname()[0] == "0.0.0.0"
    finally:
        named.close()
    for local in ("127.0.0.1", "localhost"):  # a loopback peer: loopback is enough
        near = open_link(f"udp://{local}:47300", role="host")
        try:
            assert isinstance(near, UdpTransport)
            assert near.sock.getsockname()[0] == "127.0.0.1"
        finally:
            near.close()
    pinned = open_link(f"udp://{FAR}:47300?bind=127.0.0.1", role="host")
    try:
        assert isinstance(pinned, UdpTransport)
        assert pinned.sock.getsockname()[0] == "127.0.0.1"  # configured: kept
    finally:
        pinned.close()
    with pytest.raises(ValueError, match="bind"):
        open_link(f"udp://{FAR}:47300?bind=127.0.0.1:x", role="host")


def test_failed_sends_are_counted_logged_once_and_mark_the_link_down(
    caplog: pytest.LogCaptureFixture,
) -> None:
    link = open_link(f"udp://{FAR}:47300?bind=127.0.0.1", role="host")
    try:
        with caplog.at_level("ERROR", logger="soccer.radio.transport"):
            assert link.errors.link_up
            for p in PKTS[:5]:
                link.send(p)  # never raises
        assert link.errors.counts == {"EINVAL": 5}
        assert not link.errors.link_up
        assert link.errors.last is not None and "Invalid argument" in link.errors.last
        assert len([r for r in caplog.records if "EINVAL" in r.getMessage()]) == 1
    finally:
        link.close()


def test_a_peer_name_that_does_not_resolve_is_a_counted_failure() -> None:
    link = open_link("udp://no-such-robot.invalid:47300", role="host")  # .invalid: RFC 6761
    try:
        link.send(PKTS[0])
        link.send(PKTS[1])  # within the 1 s re-resolve hold-off: counted, not looked up
        assert link.errors.counts == {"resolve": 2} and not link.errors.link_up
        assert "no-such-robot.invalid" in (link.errors.last or "")
    finally:
        link.close()


def test_link_comes_back_up_after_a_successful_send() -> None:
    port = free_port(2)
    robot = open_link(f"udp://127.0.0.1:{port}", role="robot")
    host = open_link(f"udp://127.0.0.1:{port}", role="host")
    try:
        host.errors.failed("EINVAL", "injected")  # as after a failed sendto
        assert not host.errors.link_up
        host.send(PKTS[0])
        assert robot.recv(2.0) == PKTS[0]
        assert host.errors.link_up and host.errors.counts == {"EINVAL": 1}
    finally:
        robot.close()
        host.close()


def test_a_file_that_is_not_a_serial_port_fails_naming_it(tmp_path) -> None:  # noqa: ANN001
    plain = tmp_path / "ttyUSB0"
    plain.write_bytes(b"")
    for dev in (str(plain), "/dev/null", str(tmp_path / "missing")):
        with pytest.raises(OSError, match=f"serial link '{dev}'"):
            open_link(f"serial://{dev}", role="host")


def test_serial_read_failure_is_counted_once_and_reopened(caplog) -> None:  # noqa: ANN001
    bridge = PtyBridge()
    link = SerialTransport(bridge.paths[0])
    try:
        link.ser.close()  # the port goes away under the transport (an unplugged dongle)
        with caplog.at_level("ERROR", logger="soccer.radio.transport"):
            for _ in range(5):
                assert link.recv(0.02) is None  # no traceback, no busy loop
        assert not link.errors.link_up and link.errors.total >= 1
        assert len(caplog.records) == 1
        # a second later it reopens the device; the next successful write brings it up
        end = time.monotonic() + 5.0
        while not link.errors.link_up and time.monotonic() < end:
            link.send(PKTS[0])
            link.recv(0.05)
        assert link.errors.link_up
    finally:
        link.close()
        bridge.close()
