"""The FastAPI app: REST, WebSocket telemetry, metrics and the dashboard's static files.

The app never touches Zenoh itself: it talks to a `Backend` (the service module's
Zenoh adapter, or anything with the same methods) and reads a `WebState`.
"""


import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Protocol

import fastapi_offline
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
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.routing import APIRoute
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from prometheus_client import generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.body_limit import RequestBodyLimitMiddleware

from soccer.fabric.bus import parse_ids
from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.kinematics import wrap_angle
from soccer.kernel.messages import CONTROLLERS, Estop, Goal, Pose2D
from soccer.web.errors import bad_robot_id, on_validation_error
from soccer.web.guard import Guard, GuardConfig
from soccer.web.models import (
    ArmedOut,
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
from soccer.web.stream import Broadcaster, Metrics, stream, until_disconnect

STATIC = Path(__file__).resolve().parent / "static"
# Swagger UI's dist files, from a package, so /docs works offline (no CDN)
SWAGGER_STATIC = Path(fastapi_offline.__file__).resolve().parent / "static"
DOCS_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>soccer-host web - API</title>
<link rel="stylesheet" href="/static/docs/swagger-ui.css">
<link rel="icon" href="/static/docs/favicon.png"></head>
<body><div id="swagger-ui"></div>
<script src="/static/docs/swagger-ui-bundle.js"></script>
<script src="/static/swagger-init.js"></script></body></html>
"""


class Backend(Protocol):
    state: WebState

    def set_goal(self, goal: Goal) -> None: ...
    def clear_goal(self, robot_id: int) -> bool: ...
    def get_goal(self, robot_id: int) -> Goal | None: ...
    def set_estop(self, active: bool, reason: str) -> Estop: ...
    def goal_armed(self, robot_id: int) -> bool: ...
    def arm_goal(self, robot_id: int) -> Goal | None: ...
    def disarmed_ids(self) -> list[int]: ...
    def connected(self) -> bool: ...


@dataclass
class AppConfig:
    api_token: str | None = None
    history_s: float = 30.0
    ws_rate_hz: float = 30.0
    cors_origins: list[str] = field(default_factory=list)
    allowed_hosts: list[str] = field(default_factory=list)  # besides loopback; "*": any
    max_body_bytes: int = 16 * 1024
    required_services: list[str] = field(default_factory=list)  # 503 while one is missing


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def create_app(backend: Backend, config: AppConfig | None = None) -> FastAPI:
    cfg = config or AppConfig()
    state = backend.state
    metrics = Metrics()
    bc = Broadcaster(state, cfg.ws_rate_hz)
    token = cfg.api_token.encode() if cfg.api_token else None
    guard = GuardConfig(token=token, allowed_hosts=cfg.allowed_hosts,
                        cors_origins=cfg.cors_origins)  # fmt: skip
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
        docs_url=None,
        redoc_url=None,
        description="Goals, e-stop and telemetry for the robot-soccer host. Mutating endpoints "
        "need `Authorization: Bearer <SOCCER_API_TOKEN>` when the token is set.",
    )
    # last added = outermost: the Guard (host, origin, token, JSON) answers before the
    # body limit (413) and before anything reads a body
    app.add_middleware(RequestBodyLimitMiddleware, max_body_size=cfg.max_body_bytes)
    app.add_middleware(Guard, config=guard)
    app.state.metrics, app.state.broadcaster, app.state.backend = metrics, bc, backend
    if cfg.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=cfg.cors_origins,
                           allow_methods=["*"], allow_headers=["*"])  # fmt: skip

    app.add_exception_handler(RequestValidationError, on_validation_error)  # type: ignore[arg-type]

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
        """Declares the bearer scheme in the schema; the Guard checks it before the body."""
        if not guard.token_ok(f"Bearer {cred.credentials}" if cred is not None else None):
            raise HTTPException(401, "missing or wrong bearer token",
                                headers={"WWW-Authenticate": "Bearer"})  # fmt: skip

    def known(request: Request, robot_id: int) -> int:
        raw = request.path_params.get("robot_id")
        if raw != str(robot_id):  # "01", "1.0", "+1": one id, one spelling
            raise bad_robot_id(str(raw))
        if not state.known(robot_id):
            raise HTTPException(404, f"unknown robot {robot_id}")
        return robot_id

    Known = Annotated[int, Depends(known)]
    Auth = [Depends(require_token)]
    Responses = dict[int | str, dict[str, Any]]
    r404: Responses = {404: {"model": Problem, "description": "unknown robot"}}
    r401: Responses = {401: {"model": Problem, "description": "missing or wrong bearer token"}}
    r400: Responses = {400: {"model": Problem, "description": "the body is not JSON"},
                       403: {"model": Problem, "description": "cross-origin request"},
                       413: {"model": Problem, "description": "body too large"},
                       415: {"model": Problem, "description": "body not application/json"}}

    def summary(rid: int) -> dict[str, Any]:
        g = backend.get_goal(rid)
        pose = None if g is None else Pose2D(x=g.x, y=g.y, theta=g.theta)
        extra = {} if g is None else {"robot_id": rid, "max_speed": g.max_speed,
                                      "controller": g.controller, "t_set": g.t_set,
                                      "armed": backend.goal_armed(rid)}  # fmt: skip
        return state.robot_summary(rid, pose, extra, time.time())

    def goal_out(g: Goal) -> dict[str, Any]:
        return {**g.model_dump(), "armed": backend.goal_armed(g.robot_id)}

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
        return goal_out(goal)

    @app.get("/api/robots/{robot_id}/goal", response_model=GoalOut, responses={
        404: {"model": Problem, "description": "unknown robot or no goal"}}, tags=["goals"])
    def get_goal(robot_id: Known) -> dict[str, Any]:
        """The robot's current goal (`armed`: false while a restored goal waits to be armed)."""
        g = backend.get_goal(robot_id)
        if g is None:
            raise HTTPException(404, f"robot {robot_id} has no goal")
        return goal_out(g)

    @app.post("/api/robots/{robot_id}/goal/arm", response_model=GoalOut, dependencies=Auth,
              responses={**r401, 404: {"model": Problem, "description": "unknown robot or no "
                                       "goal"}}, tags=["goals"])  # fmt: skip
    def arm_goal(robot_id: Known) -> dict[str, Any]:
        """Drive a goal restored after a restart: publish it and serve it to control."""
        g = backend.arm_goal(robot_id)
        if g is None:
            raise HTTPException(404, f"robot {robot_id} has no goal")
        return goal_out(g)

    @app.post("/api/goals/arm", response_model=ArmedOut, dependencies=Auth, responses=r401,
              tags=["goals"])  # fmt: skip
    def arm_all() -> dict[str, Any]:
        """Arm every restored goal at once."""
        armed = [backend.arm_goal(rid) for rid in backend.disarmed_ids()]
        return {"armed": [goal_out(g) for g in armed if g is not None]}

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

    @app.get("/api/health", response_model=HealthOut, tags=["health"], responses={
        503: {"model": HealthOut, "description": "something needed is missing"}})
    def health() -> Response:
        """Which services hold a liveliness token, and the age of their latest message.

        503 with `status: degraded` while something needed is missing (see `missing`)."""
        h = {k: _finite(v) for k, v in state.health(time.time()).items()}
        alive = {s["service"] for s in h["services"] if s["alive"]}
        missing = [] if backend.connected() else ["zenoh router"]
        missing += [f"service {name}" for name in cfg.required_services if name not in alive]
        if h.get("radio_link") and not h["radio_link"]["up"]:
            missing.append("radio link")
        body = HealthOut(status="degraded" if missing else "ok", missing=missing,
                         goals_disarmed=backend.disarmed_ids(), **h)  # fmt: skip
        return JSONResponse(body.model_dump(mode="json"), status_code=503 if missing else 200)

    @app.get("/metrics", tags=["health"], response_class=Response,
             responses={200: {"content": {CONTENT_TYPE_LATEST: {"schema": {"type": "string"}}}}})
    def prom() -> Response:
        """Prometheus metrics."""
        metrics.telemetry.set(state.telemetry_count)
        metrics.robots_seen.set(len(state.robots))
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    @app.websocket("/api/ws/telemetry")
    async def ws_telemetry(ws: WebSocket, robots: str | None = None) -> None:
        """Live telemetry frames, at most ws_rate_hz; `?robots=0-3,7` filters.

        A bad filter is accepted and then closed with code 1008 and the reason, so
        every client sees the same close code (a close before accept is an HTTP 403)."""
        await ws.accept()
        ids: set[int] | None = None
        if robots:
            try:
                ids = set(parse_ids(robots))
            except ValueError as exc:
                await ws.close(code=1008, reason=str(exc)[:120])
                return
        if bc.clients == 0:  # the snapshot below covers everything up to now
            bc.version = state.version
        bc.clients += 1
        metrics.ws_clients.inc()
        tasks = [asyncio.create_task(stream(ws, bc, state, ids, metrics)),
                 asyncio.create_task(until_disconnect(ws))]  # fmt: skip
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect,
                                         RuntimeError, OSError):  # fmt: skip
                    await t
            bc.clients -= 1
            metrics.ws_clients.dec()

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(DOCS_HTML)

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    from soccer.web.calibrate import frame_router
    from soccer.web.calibrate import router as calibrate_router  # the colour-sample page

    def snapshot(camera: int) -> Any:
        get = getattr(backend, "snapshot", None)  # a backend without cameras: none
        return get(camera) if get is not None else "this server has no camera link"

    app.include_router(calibrate_router)
    app.include_router(frame_router(snapshot, Auth, {
        **r401, 404: {"model": Problem, "description": "no live frame from that camera"}}))
    app.mount("/static/docs", StaticFiles(directory=SWAGGER_STATIC), name="docs-static")
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
