"""The bus port: what a service needs from the fabric, as one interface.

Two adapters implement it: `soccer.fabric.zenoh_bus.ZenohBus` (a real Zenoh session) and
`soccer.fabric.memory_bus.MemoryBus` (in one process, no router: for tests of service
logic where the router is not the point). Payloads are bytes (the JSON of
`soccer.kernel.messages`); key expressions come from `soccer.fabric.bus.keys`; the
wildcards are Zenoh's (`*` one chunk, `**` any number). See docs/architecture.md §1.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

Kind = Literal["put", "delete"]
Priority = Literal["real_time", "data"]


@dataclass(frozen=True, slots=True)
class Sample:
    """One received sample."""

    key: str
    payload: bytes
    kind: Kind = "put"
    attachment: bytes | None = None


class Handle(Protocol):
    """A declared subscriber, queryable or liveliness token."""

    def undeclare(self) -> None: ...


class Publisher(Protocol):
    """A declared publisher on one key."""

    def put(self, payload: bytes, attachment: bytes | None = None) -> None: ...

    def undeclare(self) -> None: ...


Answer = Callable[[str], list[tuple[str, bytes]]]
"""A queryable's handler: selector -> the (key, payload) replies."""


class Bus(Protocol):
    def publisher(
        self, key: str, *, priority: Priority = "data", express: bool = False
    ) -> Publisher:
        """Declare a publisher (JSON encoding)."""
        ...

    def put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None: ...

    def delete(self, key: str) -> None: ...

    def subscribe(self, key_expr: str, callback: Callable[[Sample], None]) -> Handle:
        """`callback` runs on the bus's own thread (Zenoh) or the sender's (memory)."""
        ...

    def queryable(self, key_expr: str, answer: Answer) -> Handle: ...

    def query(self, selector: str, timeout_s: float) -> list[tuple[str, bytes]]:
        """Every reply to a `get` within `timeout_s` (error replies dropped)."""
        ...

    def token(self, key: str) -> Handle:
        """A liveliness token held until undeclared."""
        ...

    def alive(self, key_expr: str, settle_s: float) -> set[str]:
        """Keys of the live tokens matching `key_expr` (collected for up to `settle_s`)."""
        ...
