"""`bus.free_port` never hands out a port twice in one process.

Zenoh sessions retry their endpoints for ever: a session or service left over from an
earlier test would join a later test's router that got the same port. With bind(0) alone,
500 ports drawn in one process repeat one almost surely (the ephemeral range holds about
28k): a repeat here is the bug."""

from __future__ import annotations

import socket

from soccer.fabric import bus


def test_free_ports_are_distinct_and_free() -> None:
    tcp = [bus.free_port() for _ in range(500)]
    udp = [bus.free_port(socket.SOCK_DGRAM) for _ in range(50)]
    assert len(set(tcp)) == len(tcp)
    assert len(set(udp)) == len(udp)
    with socket.socket() as s:  # and it is free: we can listen on it
        s.bind(("127.0.0.1", tcp[-1]))
        s.listen()
