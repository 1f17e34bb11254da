"""`soccer-host router`: a Zenoh router run in-process (used by `up`, tests, containers).

Routers mesh: `connect` lists other routers to join (`--connect tcp/OTHER:7447`,
repeatable), so one router per host meshed with its neighbours needs no zenohd (which is
not on PyPI); publications and queries cross the mesh. A router keeps retrying a neighbour
that is not up yet.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Sequence

import zenoh

from soccer.fabric.bus import DEFAULT_ENDPOINT, make_config

log = logging.getLogger(__name__)


class BackgroundRouter:
    """A router running in a thread of this process (benches, tests); `stop()` ends it."""

    def __init__(
        self, listen: str | None = None, timeout_s: float = 10.0, connect: Sequence[str] = (),
        instance: str = "0",
    ) -> None:
        from soccer.fabric.bus import free_port

        self.endpoint = listen or f"tcp/127.0.0.1:{free_port()}"
        self._stop, ready = threading.Event(), threading.Event()
        kwargs = {"listen": [self.endpoint], "connect": list(connect), "stop": self._stop,
                  "ready": ready, "instance": instance}
        self._thread = threading.Thread(target=main, kwargs=kwargs, daemon=True)
        self._thread.start()
        if not ready.wait(timeout_s):
            self.stop()
            raise RuntimeError(f"router on {self.endpoint} did not start")

    def stop(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)


def router_config(listen: Sequence[str], connect: Sequence[str] = ()) -> zenoh.Config:
    """A router's config: listen on `listen`, join the routers at `connect` (retrying them
    for ever, so neighbours may start in any order)."""
    cfg = make_config(connect=connect, listen=listen, mode="router")
    if connect:
        cfg.insert_json5("connect/timeout_ms", json.dumps(-1))
        cfg.insert_json5("connect/exit_on_failure", json.dumps(False))
    return cfg


def main(
    listen: Sequence[str] = (DEFAULT_ENDPOINT,),
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
    connect: Sequence[str] = (),
    health_file: str | None = None,
    instance: str = "0",
) -> None:
    """Run a router until `stop` is set, SIGINT/SIGTERM, or `duration_s` passes."""
    from soccer.fabric.runner import Run, serve

    def body(run: Run) -> None:
        run.announce(f"router ready on {', '.join(listen)}")
        if connect:
            log.info("router joining %s", ", ".join(connect))
        while not run.wait(3600.0):
            pass

    serve(router_config(listen, connect), "router", instance, body, stop=stop, ready=ready,
          duration_s=duration_s, health_file=health_file, router=True)
