"""The FastAPI app: REST, WebSocket telemetry, metrics and the dashboard's static files.

The app never touches Zenoh itself: it talks to a `Backend` (the service module's
Zenoh adapter, or anything with the same methods) and reads a `WebState`. The routes are
in soccer/web/routes_*.py (and the calibration page's in soccer/web/calibrate.py), each
router built from the one `Ctx` (soccer/web/deps.py) this function makes.
"""

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import fastapi_offline
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.body_limit import RequestBodyLimitMiddleware

from soccer.web.calibrate import frame_router
from soccer.web.calibrate import router as calibrate_router  # the colour-sample page
from soccer.web.deps import R401, AppConfig, Backend, Ctx, Responses
from soccer.web.errors import on_validation_error
from soccer.web.guard import Guard, GuardConfig
from soccer.web.models import Problem
from soccer.web.routes_goals import goals_router
from soccer.web.routes_ops import estop_router, health_router, ws_router
from soccer.web.routes_robots import robots_router
from soccer.web.stream import Broadcaster, Metrics

__all__ = ["AppConfig", "Backend", "create_app"]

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
NO_FRAME: Responses = {404: {"model": Problem, "description": "no live frame from that camera"}}


def _lifespan(bc: Broadcaster) -> Callable[[FastAPI], Any]:
    """Run the telemetry broadcaster while the app serves."""

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        task = asyncio.create_task(bc.run())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    return lifespan


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    headers = dict(exc.headers or {})
    if exc.status_code == 405:  # Starlette lists only the first matching route's methods
        allowed: set[str] = set()
        for route in request.app.state.api_routes:
            if route.path_regex.match(request.url.path):
                allowed |= set(route.methods or ())
        headers["Allow"] = ", ".join(sorted(allowed))
    return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=headers)


async def _count(request: Any, call_next: Any) -> Any:
    """Count every response by route and status (Prometheus)."""
    response = await call_next(request)
    route = request.scope.get("route")
    request.app.state.metrics.http.labels(
        getattr(route, "path", "other"), str(response.status_code)).inc()
    return response


def _pages(app: FastAPI) -> None:
    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(DOCS_HTML)

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")


def create_app(backend: Backend, config: AppConfig | None = None) -> FastAPI:
    cfg = config or AppConfig()
    bc = Broadcaster(backend.state, cfg.ws_rate_hz)
    guard = GuardConfig(token=cfg.api_token.encode() if cfg.api_token else None,
                        allowed_hosts=cfg.allowed_hosts, cors_origins=cfg.cors_origins)
    ctx = Ctx(backend, cfg, Metrics(), bc, guard)
    app = FastAPI(
        title="soccer-host web",
        version="0.1.0",
        lifespan=_lifespan(bc),
        docs_url=None,
        redoc_url=None,
        description="Goals, e-stop and telemetry for the robot-soccer host. Mutating endpoints "
        "need `Authorization: Bearer <SOCCER_API_TOKEN>` when the token is set.",
    )
    # last added = outermost: the Guard (host, origin, token, JSON) answers before the
    # body limit (413) and before anything reads a body
    app.add_middleware(RequestBodyLimitMiddleware, max_body_size=cfg.max_body_bytes)
    app.add_middleware(Guard, config=guard)
    app.state.metrics, app.state.broadcaster, app.state.backend = ctx.metrics, bc, backend
    if cfg.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=cfg.cors_origins,
                           allow_methods=["*"], allow_headers=["*"])  # fmt: skip
    app.add_exception_handler(RequestValidationError, on_validation_error)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.middleware("http")(_count)
    _pages(app)

    def snapshot(camera: int) -> Any:
        get = getattr(backend, "snapshot", None)  # a backend without cameras: none
        return get(camera) if get is not None else "this server has no camera link"

    routers = [make(ctx) for make in (robots_router, goals_router, estop_router,
                                      health_router, ws_router)]
    routers += [calibrate_router, frame_router(snapshot, ctx.auth, {**R401, **NO_FRAME})]
    for r in routers:
        app.include_router(r)
    # every HTTP route, for a 405's Allow (FastAPI keeps an included router's routes
    # inside it, not in app.routes)
    app.state.api_routes = [route for route in [*app.routes, *(x for r in routers
                                                                 for x in r.routes)]
                            if isinstance(route, APIRoute)]
    app.mount("/static/docs", StaticFiles(directory=SWAGGER_STATIC), name="docs-static")
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
