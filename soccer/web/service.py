"""`soccer-host web`: the thin shell that owns the Zenoh session, the SQLite goal store
and the uvicorn server around `soccer.web.app.create_app`.

Subscribes to telemetry, feedback, ball, truth, radio stats, e-stop and liveliness
(`soccer/alive/**`); publishes goals (GoalServer, which also answers late joiners'
`get`) and the e-stop (re-published every `estop_repeat_s` while active, and served
by a queryable on `soccer/estop`). Declares `soccer/alive/web/{instance}` once the
HTTP socket is listening.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import zenoh
from pydantic import Field, SecretStr, field_validator

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ConfigError, ServiceSettings
from soccer.fabric.runner import Run, serve
from soccer.kernel.messages import (
    MAX_ROBOTS,
    Ball,
    Estop,
    Feedback,
    Goal,
    RadioStats,
    Telemetry,
    Truth,
    UnidentifiedRobots,
    encode,
)
from soccer.web.frames import FrameError, LiveFrame, live_frame
from soccer.web.goals import GoalServer, GoalStore
from soccer.web.state import WebState, is_loopback

if TYPE_CHECKING:
    from soccer.web.app import AppConfig

log = logging.getLogger(__name__)


class WebSettings(ServiceSettings):
    """`soccer-host web` settings (env `SOCCER_...`, TOML table `[web]`)."""

    host: str = "127.0.0.1"
    """Bind address (anything but loopback needs SOCCER_API_TOKEN)."""
    port: int = Field(default=8000, ge=0, le=65535)
    """HTTP port."""
    db: Path = Path("data/goals.sqlite3")
    """SQLite goal store."""
    robots: int = Field(default=22, ge=0, le=MAX_ROBOTS, description="ids 0..N-1 are known")
    history_s: float = Field(default=30.0, gt=0.0, le=600.0)
    """Telemetry history kept per robot, s."""
    ws_rate_hz: float = Field(default=30.0, gt=0.0, le=60.0)
    """WebSocket telemetry rate per client, Hz."""
    estop_repeat_s: float = Field(default=0.5, gt=0.0)
    """Re-publish an active e-stop this often, s."""
    cors_origins: list[str] = []
    """Allow this browser origin (repeatable)."""
    api_token: SecretStr | None = None
    """Env SOCCER_API_TOKEN only (not an option: it would show in `ps`); empty means unset."""
    allowed_hosts: list[str] = []
    """Host names served besides loopback and a named --host; '*' serves any (no DNS
    rebinding protection)."""
    max_body_bytes: int = Field(default=16 * 1024, ge=256, le=1 << 20)
    """Request bodies over this many bytes are a 413."""
    required_services: list[str] = []
    """Services (liveliness names: control, radio, ...) whose absence makes /api/health a
    503; the zenoh router is always required."""
    resume_goals: bool = False
    """Drive the goals restored from the store at start (default: shown, held until armed)."""
    frame_timeout_s: float = Field(default=2.0, gt=0.0, le=10.0)
    """How long GET /api/vision/{camera}/frame waits for vision's snapshot, s."""
    max_frame_bytes: int = Field(default=32 << 20, ge=1 << 16, le=256 << 20)
    """A live frame (PNG) over this many bytes is refused."""

    @field_validator("robots", mode="before")
    @classmethod
    def _id_spec_means_its_count(cls, v: object) -> object:
        """`SOCCER_ROBOTS` is shared with control, which takes an id spec ("0-10"):
        accept that form too and know ids 0..max."""
        if isinstance(v, str) and ("-" in v or "," in v):
            from soccer.fabric.bus import parse_ids

            return max(parse_ids(v)) + 1
        return v

    @field_validator("api_token", mode="after")
    @classmethod
    def _empty_is_unset(cls, v: SecretStr | None) -> SecretStr | None:
        return None if v is None or not v.get_secret_value() else v


def app_config(settings: WebSettings) -> AppConfig:
    """The app's settings (soccer.web.app.AppConfig) from the service's."""
    from soccer.web.app import AppConfig  # fastapi: only when serving

    token = settings.api_token.get_secret_value() if settings.api_token else None
    hosts = list(settings.allowed_hosts)
    if settings.host not in ("0.0.0.0", "::", ""):  # a named bind address serves itself
        hosts.append(settings.host)
    return AppConfig(api_token=token, history_s=settings.history_s,
                     ws_rate_hz=settings.ws_rate_hz, cors_origins=settings.cors_origins,
                     allowed_hosts=hosts, max_body_bytes=settings.max_body_bytes,
                     required_services=settings.required_services)  # fmt: skip


def check_bind(settings: WebSettings) -> None:
    """Without an API token only loopback may be bound (exit 2 otherwise)."""
    if settings.api_token is None and not is_loopback(settings.host):
        raise ConfigError(
            f"refusing to bind {settings.host!r} without SOCCER_API_TOKEN: anyone on the "
            "network could set goals; set a token or bind 127.0.0.1"
        )


class ZenohBackend:
    """The app's port to Zenoh (see soccer.web.app.Backend)."""

    def __init__(self, session: zenoh.Session, settings: WebSettings) -> None:
        self.session = session
        self.settings = settings
        self.state = WebState(n_robots=settings.robots, history_s=settings.history_s)
        self.store = GoalStore(settings.db, resume=settings.resume_goals)
        self.goals = GoalServer(session, self.store)
        self._lock = threading.Lock()
        s = self.state
        mono = time.monotonic
        self._decls: list = [
            bus.subscribe(session, keys.ALL_TELEMETRY, Telemetry,
                          lambda _k, m: s.on_telemetry(m, mono())),
            bus.subscribe(session, keys.ALL_FEEDBACK, Feedback,
                          lambda _k, m: s.on_feedback(m, mono())),
            bus.subscribe(session, keys.BALL, Ball, lambda _k, m: s.on_ball(m)),
            bus.subscribe(session, keys.ALL_UNIDENTIFIED, UnidentifiedRobots,
                          lambda _k, m: s.on_unidentified(m, mono())),
            bus.subscribe(session, keys.TRUTH, Truth, lambda _k, m: s.on_truth(m)),
            bus.subscribe(session, keys.RADIO_STATS, RadioStats, lambda _k, m: s.on_radio_stats(m)),
            bus.subscribe(session, keys.ESTOP, Estop, lambda _k, m: s.on_estop(m)),
            session.liveliness().declare_subscriber(keys.ALL_ALIVE, self._on_alive, history=True),
            session.declare_queryable(keys.ESTOP, self._on_estop_query),
        ]  # fmt: skip
        self._estop_pub = session.declare_publisher(
            keys.ESTOP, encoding=bus.JSON, priority=zenoh.Priority.REAL_TIME, express=True
        )

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self.state.on_alive(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT, time.time())

    def _on_estop_query(self, query: zenoh.Query) -> None:
        e = self.state.estop
        if e is not None:
            query.reply(keys.ESTOP, encode(e), encoding=bus.JSON)

    # ---- Backend ----
    def set_goal(self, goal: Goal) -> None:
        self.goals.set(goal)

    def clear_goal(self, robot_id: int) -> bool:
        return self.goals.clear(robot_id)

    def get_goal(self, robot_id: int) -> Goal | None:
        return self.store.get(robot_id)

    def goal_armed(self, robot_id: int) -> bool:
        return self.store.is_armed(robot_id)

    def arm_goal(self, robot_id: int) -> Goal | None:
        return self.goals.arm(robot_id)

    def disarmed_ids(self) -> list[int]:
        return self.store.disarmed_ids()

    def connected(self) -> bool:
        """True while the session has a router (or, without one, any peer) to talk to."""
        info = self.session.info
        return bool(list(info.routers_zid()) or list(info.peers_zid()))

    def set_estop(self, active: bool, reason: str) -> Estop:
        e = Estop(active=active, reason=reason, t=time.time())
        with self._lock:
            self.state.on_estop(e)  # our own view at once (do not wait for the echo)
            self._estop_pub.put(encode(e))
        return e

    def repeat_estop(self) -> None:
        """Re-publish an active e-stop so late starters and lossy links get it."""
        e = self.state.estop
        if e is not None and e.active:
            with self._lock:
                self._estop_pub.put(encode(e))

    def snapshot(self, camera: int) -> LiveFrame | str:
        """The latest frame of `camera` from its vision service's snapshot queryable, or
        why there is none (bounded: `frame_timeout_s`, `max_frame_bytes`)."""
        why = "no vision service answered (is `soccer-host vision --camera N` running?)"
        try:
            replies = self.session.get(keys.snapshot(camera),
                                       timeout=self.settings.frame_timeout_s)
            for reply in replies:
                if reply.ok is None:
                    if reply.err is not None:
                        why = reply.err.payload.to_bytes().decode("utf-8", "replace")[:200]
                    continue
                att = reply.ok.attachment
                try:
                    return live_frame(reply.ok.payload.to_bytes(),
                                      att.to_bytes() if att is not None else None,
                                      self.settings.max_frame_bytes)
                except FrameError as exc:
                    why = str(exc)
                    log.warning("camera %d snapshot refused: %s", camera, exc)
        except zenoh.ZError as exc:
            why = f"zenoh: {exc}"
        return why

    def close(self) -> None:
        bus.close_quietly([*self._decls, self.goals, self._estop_pub])
        self.store.close()


def main(
    settings: WebSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
) -> None:
    """Serve until `stop`, SIGINT/SIGTERM or `duration_s`."""
    check_bind(settings)
    serve(settings.connect, "web", settings.instance, functools.partial(_run, settings),
          stop=stop, ready=ready, duration_s=duration_s, health_file=settings.health_file)


def _run(settings: WebSettings, run: Run) -> None:
    import uvicorn

    from soccer.web.app import create_app  # fastapi: only when serving

    backend = ZenohBackend(run.session, settings)
    app = create_app(backend, app_config(settings))
    # timeout_graceful_shutdown: a client that does not answer the close handshake
    # must not hold up SIGTERM past ~1 s (docker's grace period is 10 s)
    server = uvicorn.Server(uvicorn.Config(
        app, host=settings.host, port=settings.port, log_level="warning",
        lifespan="on", ws="websockets", ws_ping_interval=20.0,
        timeout_graceful_shutdown=1))  # fmt: skip
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    thread.start()
    try:
        while thread.is_alive():
            if not run.announced and server.started:
                port = server.servers[0].sockets[0].getsockname()[1] if server.servers else 0
                run.announce(f"web ready on http://{settings.host}:{port}")
            if run.wait(settings.estop_repeat_s if run.announced else 0.05):
                break
            backend.repeat_estop()
    finally:
        announced = run.announced
        run.close()  # the token goes before the HTTP socket does
        server.should_exit = True
        thread.join(10)
        backend.close()
    if not announced and not run.stop.is_set():
        raise ConfigError(f"web server failed to start on {settings.host}:{settings.port}")
