"""`soccer-host router`: a Zenoh router run in-process (used by `up` and by tests)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence

from soccer.fabric.bus import DEFAULT_ENDPOINT, make_config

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
    from soccer.fabric.runner import Run, serve

    def body(run: Run) -> None:
        run.announce(f"router ready on {', '.join(listen)}")
        while not run.wait(3600.0):
            pass

    serve(make_config(connect=(), listen=listen, mode="router"), "router", "0", body,
          stop=stop, ready=ready, duration_s=duration_s)
