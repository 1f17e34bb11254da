"""The bus port (`soccer.fabric.port.Bus`) over a real Zenoh session."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from soccer.fabric import bus
from soccer.fabric.port import Answer, Handle, Priority, Sample

_PRIORITY = {"real_time": zenoh.Priority.REAL_TIME, "data": zenoh.Priority.DATA}


class _Publisher:
    def __init__(self, pub: Any) -> None:
        self._pub = pub

    def put(self, payload: bytes, attachment: bytes | None = None) -> None:
        self._pub.put(payload, attachment=attachment)

    def undeclare(self) -> None:
        self._pub.undeclare()


class ZenohBus:
    """`Bus` on a `zenoh.Session` the caller opened (and closes)."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session

    def publisher(
        self, key: str, *, priority: Priority = "data", express: bool = False
    ) -> _Publisher:
        return _Publisher(self.session.declare_publisher(
            key, encoding=bus.JSON, priority=_PRIORITY[priority], express=express
        ))

    def put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        self.session.put(key, payload, encoding=bus.JSON, attachment=attachment)

    def delete(self, key: str) -> None:
        self.session.delete(key)

    def subscribe(self, key_expr: str, callback: Callable[[Sample], None]) -> Handle:
        put = zenoh.SampleKind.PUT

        def on_sample(s: zenoh.Sample) -> None:
            att = s.attachment
            callback(Sample(
                str(s.key_expr), s.payload.to_bytes(), "put" if s.kind == put else "delete",
                att.to_bytes() if att is not None else None,
            ))

        return self.session.declare_subscriber(key_expr, on_sample)

    def queryable(self, key_expr: str, answer: Answer) -> Handle:
        def on_query(q: zenoh.Query) -> None:
            for key, payload in answer(str(q.selector)):
                q.reply(key, payload, encoding=bus.JSON)

        return self.session.declare_queryable(key_expr, on_query)

    def query(self, selector: str, timeout_s: float) -> list[tuple[str, bytes]]:
        return [
            (str(r.ok.key_expr), r.ok.payload.to_bytes())
            for r in self.session.get(selector, timeout=timeout_s)
            if r.ok is not None
        ]

    def token(self, key: str) -> Handle:
        return self.session.liveliness().declare_token(key)

    def alive(self, key_expr: str, settle_s: float) -> set[str]:
        return bus.alive_snapshot(self.session, key_expr, settle_s=settle_s)
