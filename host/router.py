"""`soccer-host router`: a Zenoh router run in-process (used by `up` and by tests)."""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Sequence

from host.bus import DEFAULT_ENDPOINT, keys, make_config

log = logging.getLogger(__name__)


def main(
    listen: Sequence[str] = (DEFAULT_ENDPOINT,),
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
) -> None:
    """Run a router until `stop` is set, SIGINT/SIGTERM, or `duration_s` passes."""
    import zenoh

    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(make_config(connect=(), listen=listen, mode="router")) as session:
        token = session.liveliness().declare_token(keys.alive("router", "0"))
        log.info("router listening on %s", ", ".join(listen))
        print(f"router ready on {', '.join(listen)}", flush=True)
        if ready is not None:
            ready.set()
        stop.wait(duration_s)
        token.undeclare()
