"""One skeleton for every service's `main` (docs/architecture.md §7).

`serve(...)` does what each service used to repeat: SIGINT/SIGTERM set the stop event
(and the previous handlers come back afterwards), the Zenoh session is opened and closed,
the service's liveliness token `soccer/alive/{service}/{instance}` is declared when the
body says it is ready (`Run.announce`), the `ready` event is set then, the run is bounded
by `duration_s`, and at the end everything the body handed to `Run.keep` and the token
are undeclared in reverse order, before the session closes.

The body is the service itself: it declares what it needs on `run.session`, calls
`run.announce(...)` and loops until `run.done()`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.health import declare_alive

log = logging.getLogger(__name__)

T = TypeVar("T")
K = TypeVar("K")

SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_set(
    stop: threading.Event, signals: Sequence[signal.Signals] = SIGNALS
) -> Iterator[threading.Event]:
    """In the main thread, `signals` set `stop` while the block runs (the handlers that
    were there before come back afterwards); elsewhere (a service run in a thread by a
    test or bench) the caller's event is the only way to stop."""
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in signals:
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def stop_on_signals(signals: Sequence[signal.Signals] = SIGNALS) -> threading.Event:
    """A new event that `signals` set from now on (a command that runs until Ctrl-C and
    then exits); in the main thread only, like `signals_set`."""
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in signals:
            signal.signal(sig, lambda *_: stop.set())
    return stop


class Run:
    """What a service body gets from `serve`: the session, the stop event, the deadline."""

    def __init__(
        self,
        session: zenoh.Session,
        stop: threading.Event,
        alive_key: str,
        duration_s: float | None = None,
        ready: threading.Event | None = None,
        health_file: str | os.PathLike[str] | None = None,
        router: bool = False,
    ) -> None:
        self.session = session
        self.health_file = health_file  # the heartbeat for healthchecks (fabric/health.py)
        self.router = router
        self.stop = stop
        self.alive_key = alive_key
        self.start = time.monotonic()
        self.end = math.inf if duration_s is None else self.start + duration_s
        self._ready = ready
        self._token: Any = None
        self._kept: list[Any] = []

    @property
    def announced(self) -> bool:
        return self._token is not None

    def done(self) -> bool:
        """Stop requested, or the deadline (monotonic `end`) passed."""
        return self.stop.is_set() or time.monotonic() >= self.end

    def remaining(self) -> float:
        """Seconds to the deadline (inf without one)."""
        return self.end - time.monotonic()

    def wait(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` (cut at the deadline) for a stop; returns `done()`."""
        self.stop.wait(max(0.0, min(timeout_s, self.remaining())))
        return self.done()

    def keep(self, obj: K) -> K:
        """Undeclare (or close) `obj` when the run ends, in reverse order of `keep`."""
        self._kept.append(obj)
        return obj

    def announce(self, line: str = "") -> None:
        """The service is ready: declare its liveliness token, print `line`, set `ready`.
        Only the first call counts."""
        if self._token is not None:
            return
        self._token = declare_alive(
            self.session, self.alive_key, self.health_file, router=self.router
        )
        if line:
            log.info("%s", line)
            print(line, flush=True)
        if self._ready is not None:
            self._ready.set()

    def close(self) -> None:
        """Withdraw the token first (nobody should think we are alive), then the rest."""
        token, self._token = self._token, None
        for obj in [*([token] if token is not None else []), *reversed(self._kept)]:
            try:
                (getattr(obj, "undeclare", None) or obj.close)()
            except Exception:  # noqa: BLE001 - shutdown path, best effort
                log.debug("closing %r failed", obj, exc_info=True)
        self._kept.clear()


def serve(
    connect: Sequence[str] | zenoh.Config,
    service: str,
    instance: str,
    body: Callable[[Run], T],
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
    signals: Sequence[signal.Signals] = SIGNALS,
    health_file: str | os.PathLike[str] | None = None,
    router: bool = False,
) -> T:
    """Run `body` as the service `service`/`instance` until stop, a signal or
    `duration_s`; `connect` is the list of endpoints (or a full zenoh.Config).
    `health_file`: once announced, keep it fresh while connected (`router`: while open)
    for container healthchecks (soccer/fabric/health.py)."""
    stop = stop or threading.Event()
    config = connect if isinstance(connect, zenoh.Config) else bus.make_config(list(connect))
    with signals_set(stop, signals), zenoh.open(config) as session:
        run = Run(session, stop, keys.alive(service, instance), duration_s, ready,
                  health_file, router)
        try:
            return body(run)
        finally:
            run.close()
