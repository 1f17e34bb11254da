"""Packet transports behind one interface: UDP, serial (COBS-framed, pyserial), in-memory.

A transport moves whole packets (bytes); framing is its business. `open_link(url, role)`
builds one from a link URL:

- `udp://HOST:PORT`: the robot end (`role="robot"`, simbot) listens on HOST:PORT and
  answers to whoever sent the last valid-looking datagram; the host end (`role="host"`,
  radio) sends there from an ephemeral port. One packet per datagram.
- `serial:///dev/ttyUSB0?baud=1000000`: a byte stream, packets COBS-framed with 0x00.
- `mem://NAME`: an in-process pair (tests); the first two opens of NAME are connected.
"""

from __future__ import annotations

import queue
import select
import socket
import threading
import time
from typing import Protocol
from urllib.parse import parse_qs, urlparse

from soccer.radio.framing import StreamDecoder, frame


class Transport(Protocol):
    name: str

    @property
    def bad_frames(self) -> int: ...  # byte-stream frames dropped before the codec saw them

    def send(self, packet: bytes) -> None: ...

    def recv(self, timeout_s: float) -> bytes | None: ...

    def close(self) -> None: ...


class UdpTransport:
    MAX_DATAGRAM = 2048

    def __init__(
        self, bind: tuple[str, int] | None = None, remote: tuple[str, int] | None = None
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind or ("127.0.0.1", 0))
        self.remote = remote
        self.name = f"udp://{remote[0]}:{remote[1]}" if remote else f"udp://{bind}"
        self.oversize = 0

    @property
    def bad_frames(self) -> int:
        return self.oversize

    def send(self, packet: bytes) -> None:
        if self.remote is None:
            return  # robot end before it has heard from the host
        try:
            self.sock.sendto(packet, self.remote)
        except OSError:
            pass  # e.g. ECONNREFUSED from an earlier ICMP; a radio link is lossy anyway

    def recv(self, timeout_s: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if not r:
            return None
        try:
            data, addr = self.sock.recvfrom(self.MAX_DATAGRAM)
        except OSError:
            return None
        if len(data) > 64:
            self.oversize += 1
            return None
        self.last_peer = addr
        return data

    def reply_to_last_peer(self) -> None:
        """Robot end: answer the host that last talked to us."""
        peer = getattr(self, "last_peer", None)
        if peer is not None:
            self.remote = (str(peer[0]), int(peer[1]))

    def close(self) -> None:
        self.sock.close()


class SerialTransport:
    """pyserial byte stream with COBS framing; works on a pty (os.openpty) as well."""

    def __init__(self, port: str, baud: int = 1_000_000) -> None:
        import serial  # pyserial

        self.ser = serial.serial_for_url(port, baudrate=baud, timeout=0, write_timeout=1.0)
        self.name = f"serial://{port}?baud={baud}"
        self.decoder = StreamDecoder()
        self._pending: list[bytes] = []
        self._wlock = threading.Lock()
        self.write_errors = 0

    @property
    def bad_frames(self) -> int:
        return self.decoder.bad_frames

    def send(self, packet: bytes) -> None:
        with self._wlock:
            try:
                self.ser.write(frame(packet))
            except Exception:  # noqa: BLE001 - write timeout / unplugged dongle: drop, count
                self.write_errors += 1

    def recv(self, timeout_s: float) -> bytes | None:
        fd = self.ser.fileno()
        deadline = time.monotonic() + max(0.0, timeout_s)
        while not self._pending:
            remaining = deadline - time.monotonic()
            r, _, _ = select.select([fd], [], [], max(0.0, remaining))
            if r:
                data = self.ser.read(4096)
                if data:
                    self._pending.extend(self.decoder.feed(data))
            if not self._pending and time.monotonic() >= deadline:
                return None
        return self._pending.pop(0)

    def close(self) -> None:
        self.ser.close()


class MemoryTransport:
    """One end of an in-process link."""

    def __init__(self, name: str = "mem") -> None:
        self.name = name
        self.inbox: queue.Queue[bytes] = queue.Queue()
        self.peer: MemoryTransport | None = None
        self.closed = False

    @property
    def bad_frames(self) -> int:
        return 0

    @classmethod
    def pair(cls, name: str = "mem") -> tuple[MemoryTransport, MemoryTransport]:
        a, b = cls(f"{name}:a"), cls(f"{name}:b")
        a.peer, b.peer = b, a
        return a, b

    def send(self, packet: bytes) -> None:
        if self.peer is not None and not self.peer.closed:
            self.peer.inbox.put(bytes(packet))

    def recv(self, timeout_s: float) -> bytes | None:
        try:
            return self.inbox.get(timeout=max(0.0, timeout_s)) if timeout_s > 0 else (
                self.inbox.get_nowait())
        except queue.Empty:
            return None

    def close(self) -> None:
        self.closed = True


_MEM: dict[str, MemoryTransport] = {}
_MEM_LOCK = threading.Lock()


def open_link(url: str, role: str = "host") -> Transport:
    """Open a transport from a link URL (see module doc). ValueError on a bad URL."""
    u = urlparse(url)
    if u.scheme == "udp":
        if not u.hostname or not u.port:
            raise ValueError(f"udp link needs host and port: {url!r}")
        addr = (u.hostname, u.port)
        if role == "robot":
            return UdpTransport(bind=addr)
        return UdpTransport(remote=addr)
    if u.scheme == "serial":
        if not u.path:
            raise ValueError(f"serial link needs a device path: {url!r}")
        baud = int(parse_qs(u.query).get("baud", ["1000000"])[0])
        return SerialTransport(u.path, baud)
    if u.scheme == "mem":
        with _MEM_LOCK:
            name = u.netloc or u.path
            if name in _MEM:
                b = _MEM.pop(name)
                return b
            a, b = MemoryTransport.pair(name)
            _MEM[name] = b
            return a
    raise ValueError(f"unknown link scheme in {url!r} (udp://, serial://, mem://)")
