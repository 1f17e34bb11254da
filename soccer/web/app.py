"""The FastAPI app: REST, WebSocket telemetry, metrics and the dashboard's static files.

The app never touches Zenoh itself: it talks to a `Backend` (the service module's
Zenoh adapter, or anything with the same methods) and reads a `WebState`.
"""


import asyncio
import contextlib
import hmac
import json
import math
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Annotated, Any, Protocol

from fastapi import (
    Depends,
    FastAPI,
    HTTPException,
    Query,
    Request,
    WebSocket,
    WebSocketDisconnect,
)
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.routing import APIRoute
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST
from starlette.exceptions import HTTPException as StarletteHTTPException

from soccer.fabric.bus import parse_ids
from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.kinematics import wrap_angle
from soccer.kernel.messages import CONTROLLERS, Estop, Goal, Pose2D
from soccer.web.models import (
    EstopIn,
    EstopOut,
    FieldOut,
    GoalIn,
    GoalOut,
    HealthOut,
    HistoryOut,
    Problem,
    RobotOut,
    RobotsOut,
)
from soccer.web.state import WebState

STATIC = Path(__file__).resolve().parent / "static"


class Backend(Protocol):
    state: WebState

    def set_goal(self, goal: Goal) -> None: ...
    def clear_goal(self, robot_id: int) -> bool: ...
    def get_goal(self, robot_id: int) -> Goal | None: ...
    def set_estop(self, active: bool, reason: str) -> Estop: ...


@dataclass
class AppConfig:
    api_token: str | None = None
    history_s: float = 30.0
    ws_rate_hz: float = 30.0
    cors_origins: list[str] = field(default_factory=list)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.http = Counter("soccer_web_http_requests", "HTTP requests", ["route", "status"],
                            registry=r)  # fmt: skip
        self.goal_latency = Histogram("soccer_web_goal_put_seconds", "PUT goal handling time",
                                      registry=r)  # fmt: skip
        self.ws_clients = Gauge("soccer_web_ws_clients", "connected WebSocket clients", registry=r)
        self.ws_frames = Counter("soccer_web_ws_frames", "WebSocket frames sent", registry=r)
        self.telemetry = Gauge("soccer_web_telemetry_received", "telemetry messages received",
                               registry=r)  # fmt: skip
        self.estop = Gauge("soccer_web_estop_active", "1 while the e-stop is active", registry=r)
        self.robots_seen = Gauge("soccer_web_robots_seen", "robots seen on Zenoh", registry=r)


class Broadcaster:
    """One shared frame per tick (<= ws_rate_hz) for every WebSocket client."""

    def __init__(self, state: WebState, rate_hz: float) -> None:
        self.state = state
        self.period = 1.0 / max(0.5, min(rate_hz, 60.0))
        self.seq = 0
        self.version = 0
        self.robots: list[dict[str, Any]] = []
        self.text = ""
        self.clients = 0
        self.cond = asyncio.Condition()

    def frame(self, robots: list[dict[str, Any]]) -> dict[str, Any]:
        est = self.state.estop
        return {"type": "telemetry", "seq": self.seq, "t": time.time(), "robots": robots,
                "ball": self.state.ball_json(), "estop": bool(est and est.active),
                "unidentified": self.state.unidentified_json(time.monotonic())}  # fmt: skip

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        tick = loop.time()
        while True:  # fixed-rate ticks (not sleep(period) after the work, which drifts)
            tick += self.period
            now = loop.time()
            if tick < now - self.period:
                tick = now
            await asyncio.sleep(max(0.0, tick - now))
            if self.clients == 0:
                self.version = self.state.version
                continue
            version, robots = self.state.changed_since(self.version)
            if not robots:
                continue
            self.version = version
            self.seq += 1
            self.robots = robots
            self.text = json.dumps(self.frame(robots), allow_nan=False)
            async with self.cond:
                self.cond.notify_all()


def _newer(bc: Broadcaster, seq: int) -> bool:
    return bc.seq > seq


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _json_safe(obj: Any) -> Any:
    """Non-finite floats as strings ('nan', 'inf'), so 422 bodies can echo bad input."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if obj is None or isinstance(obj, str | int | float | bool):
        return obj
    return str(obj)


def create_app(backend: Backend, config: AppConfig | None = None) -> FastAPI:
    cfg = config or AppConfig()
    state = backend.state
    metrics = Metrics()
    bc = Broadcaster(state, cfg.ws_rate_hz)
    token = cfg.api_token.encode() if cfg.api_token else None
    bearer = HTTPBearer(auto_error=False, description="SOCCER_API_TOKEN, when set")

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        task = asyncio.create_task(bc.run())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    app = FastAPI(
        title="soccer-host web",
        version="0.1.0",
        lifespan=lifespan,
        description="Goals, e-stop and telemetry for the robot-soccer host. Mutating endpoints "
        "need `Authorization: Bearer <SOCCER_API_TOKEN>` when the token is set.",
    )
    app.state.metrics, app.state.broadcaster, app.state.backend = metrics, bc, backend
    if cfg.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=cfg.cors_origins,
                           allow_methods=["*"], allow_headers=["*"])  # fmt: skip

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": _json_safe(list(exc.errors()))}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # Starlette lists only the first matching route's methods
            allowed: set[str] = set()
            for route in app.routes:
                if isinstance(route, APIRoute) and route.path_regex.match(request.url.path):
                    allowed |= set(route.methods or ())
            headers["Allow"] = ", ".join(sorted(allowed))
        return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=headers)

    @app.middleware("http")
    async def count(request: Any, call_next: Any) -> Any:
        response = await call_next(request)
        route = request.scope.get("route")
        metrics.http.labels(getattr(route, "path", "other"), str(response.status_code)).inc()
        return response

    def require_token(
        cred: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
    ) -> None:
        if token is None:
            return
        given = cred.credentials.encode() if cred is not None else b""
        if not hmac.compare_digest(given, token):
            raise HTTPException(401, "missing or wrong bearer token",
                                headers={"WWW-Authenticate": "Bearer"})  # fmt: skip

    def known(robot_id: int) -> int:
        if not state.known(robot_id):
            raise HTTPException(404, f"unknown robot {robot_id}")
        return robot_id

    Known = Annotated[int, Depends(known)]
    Auth = [Depends(require_token)]
    Responses = dict[int | str, dict[str, Any]]
    r404: Responses = {404: {"model": Problem, "description": "unknown robot"}}
    r401: Responses = {401: {"model": Problem, "description": "missing or wrong bearer token"}}
    r400: Responses = {400: {"model": Problem, "description": "the body is not JSON"}}

    def summary(rid: int) -> dict[str, Any]:
        g = backend.get_goal(rid)
        pose = None if g is None else Pose2D(x=g.x, y=g.y, theta=g.theta)
        extra = {} if g is None else {"robot_id": rid, "max_speed": g.max_speed,
                                      "controller": g.controller, "t_set": g.t_set}  # fmt: skip
        return state.robot_summary(rid, pose, extra, time.time())

    @app.get("/api/field", response_model=FieldOut, tags=["robots"])
    def get_field() -> dict[str, Any]:
        """Field geometry (m), robot radius (m) and the controller names."""
        return {"x_min": FIELD.x_min, "x_max": FIELD.x_max, "y_min": FIELD.y_min,
                "y_max": FIELD.y_max, "robot_radius": ROBOT_RADIUS_M,
                "controllers": list(CONTROLLERS), "history_s": cfg.history_s}  # fmt: skip

    @app.get("/api/robots", response_model=RobotsOut, tags=["robots"])
    def list_robots() -> dict[str, Any]:
        """Every known robot: latest pose, state, goal, controller, errors, delay, link."""
        return {"robots": [summary(rid) for rid in state.known_ids()]}

    @app.get("/api/robots/{robot_id}", response_model=RobotOut, responses=r404, tags=["robots"])
    def get_robot(robot_id: Known) -> dict[str, Any]:
        """One robot's latest facts."""
        return summary(robot_id)

    @app.put("/api/robots/{robot_id}/goal", response_model=GoalOut, dependencies=Auth,
             responses={**r404, **r401, **r400}, tags=["goals"])  # fmt: skip
    def put_goal(robot_id: Known, body: GoalIn) -> dict[str, Any]:
        """Set the goal pose; stored (survives restarts) and published on Zenoh."""
        t0 = time.perf_counter()
        goal = Goal(robot_id=robot_id, x=body.x, y=body.y, theta=float(wrap_angle(body.theta)),
                    max_speed=body.max_speed, controller=body.controller,
                    t_set=time.time())  # fmt: skip
        backend.set_goal(goal)
        metrics.goal_latency.observe(time.perf_counter() - t0)
        return goal.model_dump()

    @app.get("/api/robots/{robot_id}/goal", response_model=GoalOut, responses={
        404: {"model": Problem, "description": "unknown robot or no goal"}}, tags=["goals"])
    def get_goal(robot_id: Known) -> dict[str, Any]:
        """The robot's current goal."""
        g = backend.get_goal(robot_id)
        if g is None:
            raise HTTPException(404, f"robot {robot_id} has no goal")
        return g.model_dump()

    @app.delete("/api/robots/{robot_id}/goal", status_code=204, dependencies=Auth,
                responses={**r404, **r401}, tags=["goals"])  # fmt: skip
    def delete_goal(robot_id: Known) -> Response:
        """Clear the goal (published as a Zenoh DELETE on the goal key)."""
        backend.clear_goal(robot_id)
        return Response(status_code=204)

    @app.get("/api/robots/{robot_id}/telemetry", response_model=HistoryOut, responses=r404,
             tags=["robots"])  # fmt: skip
    def telemetry(
        robot_id: Known,
        seconds: Annotated[float, Query(gt=0.0, le=cfg.history_s, allow_inf_nan=False,
                                        description="how far back, s")] = 10.0,  # fmt: skip
    ) -> dict[str, Any]:
        """Recent telemetry of one robot from the bounded history buffer."""
        return {"robot_id": robot_id, "seconds": seconds,
                "columns": state.history(robot_id, seconds, time.time())}  # fmt: skip

    def estop_out(e: Estop | None) -> dict[str, Any]:
        if e is None:
            return {"active": False, "reason": "", "t": None}
        return {"active": e.active, "reason": e.reason, "t": e.t}

    @app.get("/api/estop", response_model=EstopOut, tags=["estop"])
    def get_estop() -> dict[str, Any]:
        """Current e-stop state (as last seen on Zenoh)."""
        return estop_out(state.estop)

    @app.post("/api/estop", response_model=EstopOut, dependencies=Auth,
              responses={**r401, **r400},
              tags=["estop"])  # fmt: skip
    def post_estop(body: EstopIn | None = None) -> dict[str, Any]:
        """Emergency stop for all robots."""
        e = backend.set_estop(True, body.reason if body else "web e-stop")
        metrics.estop.set(1)
        return estop_out(e)

    @app.delete("/api/estop", response_model=EstopOut, dependencies=Auth, responses=r401,
                tags=["estop"])  # fmt: skip
    def delete_estop() -> dict[str, Any]:
        """Release the emergency stop."""
        e = backend.set_estop(False, "released from web")
        metrics.estop.set(0)
        return estop_out(e)

    @app.get("/api/health", response_model=HealthOut, tags=["health"])
    def health() -> dict[str, Any]:
        """Which services hold a liveliness token, and the age of their latest message."""
        h = state.health(time.time())
        return {"status": "ok", **{k: _finite(v) for k, v in h.items()}}

    @app.get("/metrics", tags=["health"], response_class=Response,
             responses={200: {"content": {CONTENT_TYPE_LATEST: {"schema": {"type": "string"}}}}})
    def prom() -> Response:
        """Prometheus metrics."""
        metrics.telemetry.set(state.telemetry_count)
        metrics.robots_seen.set(len(state.robots))
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    @app.websocket("/api/ws/telemetry")
    async def ws_telemetry(ws: WebSocket, robots: str | None = None) -> None:
        """Live telemetry frames, at most ws_rate_hz; `?robots=0-3,7` filters."""
        ids: set[int] | None = None
        if robots:
            try:
                ids = set(parse_ids(robots))
            except ValueError as exc:
                await ws.close(code=1008, reason=str(exc)[:120])
                return
        await ws.accept()
        if bc.clients == 0:  # the snapshot below covers everything up to now
            bc.version = state.version
        bc.clients += 1
        metrics.ws_clients.inc()
        seq = bc.seq
        try:
            _, first = state.changed_since(0, ids)
            await ws.send_text(json.dumps(bc.frame(first), allow_nan=False))
            while True:
                async with bc.cond:
                    await bc.cond.wait_for(partial(_newer, bc, seq))
                missed = bc.seq > seq + 1
                seq = bc.seq
                if missed:  # a slow client: send everything it may have missed
                    _, robs = state.changed_since(0, ids)
                    text = json.dumps(bc.frame(robs), allow_nan=False)
                elif ids is None:
                    text = bc.text
                else:
                    robs = [r for r in bc.robots if r["id"] in ids]
                    if not robs:
                        continue
                    text = json.dumps(bc.frame(robs), allow_nan=False)
                await ws.send_text(text)
                metrics.ws_frames.inc()
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            bc.clients -= 1
            metrics.ws_clients.dec()

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    from soccer.web.calibrate import router as calibrate_router  # the colour-sample page

    app.include_router(calibrate_router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
