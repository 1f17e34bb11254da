"""`soccer-host router`: a Zenoh router run in-process (used by `up` and by tests)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence

from soccer.fabric.bus import DEFAULT_ENDPOINT, keys, make_config
from soccer.fabric.config import stop_event

log = logging.getLogger(__name__)


class BackgroundRouter:
    """A router running in a thread of this process (benches, tests); `stop()` ends it."""

    def __init__(self, listen: str | None = None, timeout_s: float = 10.0) -> None:
        from soccer.fabric.bus import free_port

        self.endpoint = listen or f"tcp/127.0.0.1:{free_port()}"
        self._stop, ready = threading.Event(), threading.Event()
        self._thread = threading.Thread(
            target=main, kwargs={"listen": [self.endpoint], "stop": self._stop, "ready": ready},
            daemon=True,
        )
        self._thread.start()
        if not ready.wait(timeout_s):
            self.stop()
            raise RuntimeError(f"router on {self.endpoint} did not start")

    def stop(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)


def main(
    listen: Sequence[str] = (DEFAULT_ENDPOINT,),
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
) -> None:
    """Run a router until `stop` is set, SIGINT/SIGTERM, or `duration_s` passes."""
    import zenoh

    stop = stop_event(stop)
    with zenoh.open(make_config(connect=(), listen=listen, mode="router")) as session:
        token = session.liveliness().declare_token(keys.alive("router", "0"))
        log.info("router listening on %s", ", ".join(listen))
        print(f"router ready on {', '.join(listen)}", flush=True)
        if ready is not None:
            ready.set()
        stop.wait(duration_s)
        token.undeclare()
