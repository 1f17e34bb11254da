"""Packet transports behind one interface: UDP, serial (COBS-framed, pyserial), in-memory.

A transport moves whole packets (bytes); framing is its business. `open_link(url, role)`
builds one from a link URL:

- `udp://HOST:PORT[?bind=ADDR]`: the robot end (`role="robot"`, simbot) listens on
  HOST:PORT and answers to whoever sent the last valid-looking datagram; the host end
  (`role="host"`, radio) sends there from an ephemeral port bound to the wildcard address
  (loopback when HOST is a loopback address; or ADDR), so a peer on another host or
  container is reachable. HOST is resolved
  when first needed and again after a failure (at most once a second), so a peer whose
  name does not resolve yet (a container still starting) is a counted send error, not a
  start-up failure. One packet per datagram.
- `serial:///dev/ttyUSB0?baud=1000000`: a byte stream, packets COBS-framed with 0x00.
- `mem://NAME`: an in-process pair (tests); the first two opens of NAME are connected.

A send never raises: a failure is counted by cause in the transport's `errors`
(`LinkErrors`), logged once per cause, and makes `errors.link_up` False until a send
succeeds again (docs/radio-protocol.md, "Link health").
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import queue
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Protocol
from urllib.parse import parse_qs, urlparse

from soccer.radio.framing import StreamDecoder, frame

log = logging.getLogger(__name__)


def error_cause(exc: BaseException) -> str:
    """A short, stable name for why an I/O call failed: the errno name (`EINVAL`,
    `ENETUNREACH`, ...), `resolve` for a name that does not resolve, else the type name."""
    if isinstance(exc, socket.gaierror):
        return "resolve"
    code = getattr(exc, "errno", None)
    if isinstance(code, int) and code in errno.errorcode:
        return errno.errorcode[code]
    return type(exc).__name__


@dataclass
class LinkErrors:
    """Failed link operations of one transport: counted by cause, logged once per cause.

    `link_up` is False from a failed send (or a failed read of a byte stream) until the
    next successful one.
    """

    name: str = ""
    counts: dict[str, int] = field(default_factory=dict)
    last: str | None = None  # message of the latest failure
    link_up: bool = True

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def failed(self, cause: str, detail: str) -> None:
        first = cause not in self.counts
        self.counts[cause] = self.counts.get(cause, 0) + 1
        self.last = f"{cause}: {detail}"
        self.link_up = False
        if first:
            log.error("link %s: %s (logged once per cause; counted in soccer/radio/stats)",
                      self.name, self.last)

    def ok(self) -> None:
        if not self.link_up:
            log.info("link %s: up again", self.name)
        self.link_up = True


class Transport(Protocol):
    name: str

    @property
    def bad_frames(self) -> int: ...  # byte-stream frames dropped before the codec saw them

    @property
    def errors(self) -> LinkErrors: ...  # failed sends / reads, by cause

    def send(self, packet: bytes) -> None: ...

    def recv(self, timeout_s: float) -> bytes | None: ...

    def close(self) -> None: ...


def _default_bind(peer: str, family: int) -> tuple[str, int]:
    """Where a host-end socket binds when not configured: loopback for a loopback peer
    (nothing else can reach it), else the wildcard. A loopback-bound socket cannot reach
    another host: sendto fails with EINVAL, e.g. to ("simbot", 47300) in docker."""
    v6 = family == socket.AF_INET6
    try:
        loop = peer == "localhost" or ipaddress.ip_address(peer).is_loopback
    except ValueError:
        loop = False  # a name: it may resolve anywhere
    if loop:
        return ("::1" if v6 else "127.0.0.1", 0)
    return ("::" if v6 else "0.0.0.0", 0)


class UdpTransport:
    MAX_DATAGRAM = 2048
    RESOLVE_RETRY_S = 1.0

    def __init__(
        self, bind: tuple[str, int] | None = None, remote: tuple[str, int] | None = None
    ) -> None:
        self.remote = remote
        self.name = f"udp://{remote[0]}:{remote[1]}" if remote else f"udp://{bind}"
        self.errors = LinkErrors(self.name)
        family = socket.AF_INET
        host = (bind or remote or ("", 0))[0]
        if ":" in host:  # an IPv6 literal (udp://[::1]:9750)
            family = socket.AF_INET6
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind or _default_bind(host, family))
        self._addr: tuple[str, int] | None = None  # resolved remote
        self._next_resolve = 0.0
        self._resolve_error = ""
        self._reresolve = False
        self.oversize = 0

    @property
    def bad_frames(self) -> int:
        return self.oversize

    def _resolved(self) -> tuple[str, int] | None:
        """The remote's address; its name is resolved when first needed and again after a
        failed send (a container may have a new address), at most once a second."""
        if self.remote is None:
            return None
        now = time.monotonic()
        if self._addr is not None and not self._reresolve:
            return self._addr
        if now < self._next_resolve:
            return self._addr
        self._next_resolve = now + self.RESOLVE_RETRY_S
        self._reresolve = False
        try:
            info = socket.getaddrinfo(self.remote[0], self.remote[1], self.sock.family,
                                      socket.SOCK_DGRAM)
        except OSError as exc:
            self._resolve_error = f"{self.remote[0]!r} does not resolve: {exc}"
            return self._addr
        addr = info[0][4]
        self._addr = (str(addr[0]), int(addr[1]))
        return self._addr

    def send(self, packet: bytes) -> None:
        if self.remote is None:
            return  # robot end before it has heard from the host
        addr = self._resolved()
        if addr is None:
            self.errors.failed("resolve", self._resolve_error)
            return
        try:
            self.sock.sendto(packet, addr)
        except OSError as exc:
            self.errors.failed(error_cause(exc), f"sendto {addr}: {exc}")
            self._reresolve = True
            return
        self.errors.ok()

    def recv(self, timeout_s: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if not r:
            return None
        try:
            data, addr = self.sock.recvfrom(self.MAX_DATAGRAM)
        except OSError:
            return None  # e.g. ECONNREFUSED from an earlier ICMP: nothing to read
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
            self._addr, self._reresolve = self.remote, False

    def close(self) -> None:
        self.sock.close()


class SerialTransport:
    """pyserial byte stream with COBS framing; works on a pty (os.openpty) as well.

    Opening raises `OSError` naming the device when it is missing or is not a serial port
    (a plain file, /dev/null: "Inappropriate ioctl for device"). A read or write that
    fails later (a dongle unplugged) is counted in `errors` and logged once per cause; the
    port is then reopened at most once a second until it works again.
    """

    REOPEN_S = 1.0

    def __init__(self, port: str, baud: int = 1_000_000) -> None:
        self.port = port
        self.baud = baud
        self.name = f"serial://{port}?baud={baud}"
        self.errors = LinkErrors(self.name)
        self.ser = self._open()
        self.decoder = StreamDecoder()
        self._pending: list[bytes] = []
        self._wlock = threading.Lock()
        self._reopen_at = 0.0
        self._broken = False  # a read or write failed: reopen before the next use

    def _open(self):  # noqa: ANN202 - serial.Serial (pyserial has no type hints)
        import serial  # pyserial

        try:
            return serial.serial_for_url(self.port, baudrate=self.baud, timeout=0,
                                         write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise OSError(f"serial link {self.port!r} cannot be used as a serial port: "
                          f"{exc}") from None

    @property
    def write_errors(self) -> int:
        return self.errors.total

    @property
    def bad_frames(self) -> int:
        return self.decoder.bad_frames

    def _failed(self, exc: BaseException, what: str) -> None:
        self.errors.failed(error_cause(exc), f"{what} {self.port}: {exc}")
        self._broken = True
        self._reopen_at = time.monotonic() + self.REOPEN_S

    def _reopen(self) -> bool:
        """After a failure: reopen the port (at most once a second); True when usable.
        The link counts as up again only after a write or read succeeds."""
        if not self._broken:
            return True
        if time.monotonic() < self._reopen_at:
            return False
        try:
            self.ser.close()
        except Exception:  # noqa: BLE001, S110 - it is already broken
            pass
        try:
            self.ser = self._open()
        except OSError as exc:
            self._failed(exc, "reopen")
            return False
        self._broken = False
        return True

    def send(self, packet: bytes) -> None:
        with self._wlock:
            if not self._reopen():
                self.errors.failed(*self._down_cause())
                return
            try:
                self.ser.write(frame(packet))
            except Exception as exc:  # noqa: BLE001 - write timeout / unplugged dongle
                self._failed(exc, "write to")
                return
            self.errors.ok()

    def _down_cause(self) -> tuple[str, str]:
        last = self.errors.last or "down: reopening"
        cause, _, detail = last.partition(": ")
        return cause, detail

    def recv(self, timeout_s: float) -> bytes | None:
        deadline = time.monotonic() + max(0.0, timeout_s)
        while not self._pending:
            remaining = deadline - time.monotonic()
            with self._wlock:
                usable = self._reopen()
            if not usable:
                time.sleep(max(0.0, min(remaining, 0.05)))
            else:
                try:
                    r, _, _ = select.select([self.ser.fileno()], [], [], max(0.0, remaining))
                    data = self.ser.read(4096) if r else b""
                except Exception as exc:  # noqa: BLE001 - unplugged dongle, closed port
                    with self._wlock:
                        self._failed(exc, "read from")
                    data = b""
                if data:
                    self.errors.ok()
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
        self.errors = LinkErrors(name)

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


def _udp_bind(url: str, query: dict[str, list[str]]) -> tuple[str, int] | None:
    """`?bind=ADDR` or `?bind=ADDR:PORT` of a host-end UDP link (default: wildcard)."""
    if "bind" not in query:
        return None
    spec = query["bind"][0]
    host, port = spec.rsplit(":", 1) if spec.count(":") == 1 else (spec, "0")
    try:
        return host, int(port)
    except ValueError:
        raise ValueError(f"bad bind address {spec!r} in {url!r} (ADDR or ADDR:PORT)") from None


def open_link(url: str, role: str = "host") -> Transport:
    """Open a transport from a link URL (see module doc). ValueError on a bad URL."""
    u = urlparse(url)
    if u.scheme == "udp":
        if not u.hostname or not u.port:
            raise ValueError(f"udp link needs host and port: {url!r}")
        addr = (u.hostname, u.port)
        if role == "robot":
            return UdpTransport(bind=addr)
        return UdpTransport(bind=_udp_bind(url, parse_qs(u.query)), remote=addr)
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
