"""Cheap container healthchecks: a heartbeat file each service keeps fresh while it is up.

A healthcheck that starts `soccer-host health` (a new Python process importing the project
and opening a Zenoh session) every 10 s per container costs about a core-second each time;
on a 2-core machine every service stalls in step with them and robots go `stale`. Instead,
each service, once ready, touches a file every `period_s` from a thread of its own process
while its Zenoh session is connected to a router (a router: while it runs). The container
healthcheck only compares the file's age with the clock (a shell `test`, no Python):

    test $(( $(date +%s) - $(stat -c %Y "$SOCCER_HEALTH_FILE") )) -lt 10

The file is removed when the service stops and when it starts, so a restarted service is
not healthy on the strength of its previous run. `health_file=None` (the default outside
the image) turns the heartbeat off.
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

DEFAULT_PERIOD_S = 2.0


def connected(session: Any, router: bool = False) -> bool:
    """Whether a Zenoh session is up: a router's while it is open, a peer's or client's
    while it is connected to at least one router (O(µs) local calls, no network)."""
    try:
        if session.is_closed():
            return False
        return router or any(True for _ in session.info.routers_zid())
    except Exception:  # noqa: BLE001 - a closed session is simply not connected
        return False


class Heartbeat:
    """Touches `path` every `period_s` while `session` is connected; `stop()` ends it and
    removes the file."""

    def __init__(
        self, path: str | os.PathLike[str], session: Any, period_s: float = DEFAULT_PERIOD_S,
        router: bool = False,
    ) -> None:
        self.path = Path(path)
        self.session = session
        self.router = router
        self.period_s = period_s
        self.beats = 0
        self._stop = threading.Event()
        self._remove()
        self._thread = threading.Thread(target=self._run, name="heartbeat", daemon=True)
        self._thread.start()

    def _remove(self) -> None:
        try:
            self.path.unlink(missing_ok=True)
        except OSError as exc:
            log.warning("cannot remove heartbeat file %s: %s", self.path, exc)

    def _run(self) -> None:
        warned = False
        while True:
            if connected(self.session, self.router):
                try:
                    self.path.touch()
                    self.beats += 1
                    warned = False
                except OSError as exc:
                    if not warned:
                        log.warning("cannot write heartbeat file %s: %s", self.path, exc)
                        warned = True
            if self._stop.wait(self.period_s):
                return

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(self.period_s + 1.0)
        self._remove()


class Alive:
    """A service's liveliness token plus (optionally) its heartbeat, undeclared together."""

    def __init__(self, token: Any, heartbeat: Heartbeat | None) -> None:
        self.token = token
        self.heartbeat = heartbeat

    def undeclare(self) -> None:
        if self.heartbeat is not None:
            self.heartbeat.stop()
        self.token.undeclare()


def declare_alive(
    session: Any, key: str, health_file: str | os.PathLike[str] | None = None,
    period_s: float = DEFAULT_PERIOD_S, router: bool = False,
) -> Alive:
    """Declare the liveliness token `key` (`soccer/alive/<service>/<instance>`) and, when
    `health_file` is set, start the heartbeat that container healthchecks read."""
    token = session.liveliness().declare_token(key)
    beat = Heartbeat(health_file, session, period_s, router) if health_file else None
    return Alive(token, beat)
