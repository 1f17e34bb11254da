"""The bus port (`soccer.fabric.port.Bus`) in one process, without a router.

For tests of service logic where the router is not the point. Delivery is synchronous:
a `put` runs every matching subscriber's callback in the caller's thread before it
returns, so a test needs no wait to see what a put caused. Key expressions match as in
Zenoh (`zenoh.KeyExpr.intersects`: `*` one chunk, `**` any number).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from soccer.fabric.port import Answer, Priority, Sample


def _match(expr: str, key: str) -> bool:
    return bool(zenoh.KeyExpr(expr).intersects(zenoh.KeyExpr(key)))


@dataclass(eq=False)
class _Decl:
    bus: MemoryBus
    table: list[_Decl]
    key: str
    callback: Callable[[Sample], None] | None = None
    answer: Answer | None = None

    def undeclare(self) -> None:
        with self.bus._lock:
            if self in self.table:
                self.table.remove(self)


@dataclass(eq=False)
class _Publisher:
    bus: MemoryBus
    key: str
    priority: Priority
    express: bool

    def put(self, payload: bytes, attachment: bytes | None = None) -> None:
        self.bus.put(self.key, payload, attachment)

    def undeclare(self) -> None:
        pass


@dataclass
class MemoryBus:
    """Publishers, subscribers, queryables and liveliness tokens in memory.

    `sent` keeps every (key, payload) put, in order, for assertions."""

    sent: list[tuple[str, bytes]] = field(default_factory=list)
    _subs: list[_Decl] = field(default_factory=list)
    _queryables: list[_Decl] = field(default_factory=list)
    _tokens: list[_Decl] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def publisher(
        self, key: str, *, priority: Priority = "data", express: bool = False
    ) -> _Publisher:
        return _Publisher(self, key, priority, express)

    def _deliver(self, sample: Sample) -> None:
        with self._lock:
            self.sent.append((sample.key, sample.payload))
            subs = [s for s in self._subs if _match(s.key, sample.key)]
        for s in subs:
            assert s.callback is not None
            s.callback(sample)

    def put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        self._deliver(Sample(key, bytes(payload), "put", attachment))

    def delete(self, key: str) -> None:
        self._deliver(Sample(key, b"", "delete"))

    def subscribe(self, key_expr: str, callback: Callable[[Sample], None]) -> _Decl:
        d = _Decl(self, self._subs, key_expr, callback=callback)
        with self._lock:
            self._subs.append(d)
        return d

    def queryable(self, key_expr: str, answer: Answer) -> _Decl:
        d = _Decl(self, self._queryables, key_expr, answer=answer)
        with self._lock:
            self._queryables.append(d)
        return d

    def query(self, selector: str, timeout_s: float) -> list[tuple[str, bytes]]:
        with self._lock:
            qs = [q for q in self._queryables if _match(q.key, selector)]
        return [reply for q in qs if q.answer is not None for reply in q.answer(selector)]

    def token(self, key: str) -> _Decl:
        d = _Decl(self, self._tokens, key)
        with self._lock:
            self._tokens.append(d)
        return d

    def alive(self, key_expr: str, settle_s: float) -> set[str]:
        with self._lock:
            return {t.key for t in self._tokens if _match(key_expr, t.key)}
