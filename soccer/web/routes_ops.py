"""The e-stop, health and Prometheus metrics, and the live telemetry WebSocket."""

import asyncio
import contextlib
import math
import time
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.responses import JSONResponse, Response
from prometheus_client import generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from soccer.fabric.bus import parse_ids
from soccer.kernel.messages import Estop
from soccer.web.deps import R400, R401, Ctx, Responses
from soccer.web.models import EstopIn, EstopOut, HealthOut
from soccer.web.stream import stream, until_disconnect


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _estop_out(e: Estop | None) -> dict[str, Any]:
    if e is None:
        return {"active": False, "reason": "", "t": None}
    return {"active": e.active, "reason": e.reason, "t": e.t}


def estop_router(ctx: Ctx) -> APIRouter:
    r = APIRouter(tags=["estop"])

    @r.get("/api/estop", response_model=EstopOut)
    def get_estop() -> dict[str, Any]:
        """Current e-stop state (as last seen on Zenoh)."""
        return _estop_out(ctx.state.estop)

    @r.post("/api/estop", response_model=EstopOut, dependencies=ctx.auth,
            responses={**R401, **R400})
    def post_estop(body: EstopIn | None = None) -> dict[str, Any]:
        """Emergency stop for all robots."""
        e = ctx.backend.set_estop(True, body.reason if body else "web e-stop")
        ctx.metrics.estop.set(1)
        return _estop_out(e)

    @r.delete("/api/estop", response_model=EstopOut, dependencies=ctx.auth, responses=R401)
    def delete_estop() -> dict[str, Any]:
        """Release the emergency stop."""
        e = ctx.backend.set_estop(False, "released from web")
        ctx.metrics.estop.set(0)
        return _estop_out(e)

    return r


def health_router(ctx: Ctx) -> APIRouter:
    r = APIRouter(tags=["health"])
    prom_ok: Responses = {200: {"content": {CONTENT_TYPE_LATEST: {"schema": {"type": "string"}}}}}

    @r.get("/api/health", response_model=HealthOut, responses={
        503: {"model": HealthOut, "description": "something needed is missing"}})
    def health() -> Response:
        """Which services hold a liveliness token, and the age of their latest message.

        503 with `status: degraded` while something needed is missing (see `missing`)."""
        h = {k: _finite(v) for k, v in ctx.state.health(time.time()).items()}
        alive = {s["service"] for s in h["services"] if s["alive"]}
        missing = [] if ctx.backend.connected() else ["zenoh router"]
        missing += [f"service {name}" for name in ctx.cfg.required_services if name not in alive]
        if h.get("radio_link") and not h["radio_link"]["up"]:
            missing.append("radio link")
        body = HealthOut(status="degraded" if missing else "ok", missing=missing,
                         goals_disarmed=ctx.backend.disarmed_ids(), **h)  # fmt: skip
        return JSONResponse(body.model_dump(mode="json"), status_code=503 if missing else 200)

    @r.get("/metrics", response_class=Response, responses=prom_ok)
    def prom() -> Response:
        """Prometheus metrics."""
        ctx.metrics.telemetry.set(ctx.state.telemetry_count)
        ctx.metrics.robots_seen.set(len(ctx.state.robots))
        return Response(generate_latest(ctx.metrics.registry), media_type=CONTENT_TYPE_LATEST)

    return r


def ws_router(ctx: Ctx) -> APIRouter:
    r = APIRouter()
    bc, state, metrics = ctx.bc, ctx.state, ctx.metrics

    @r.websocket("/api/ws/telemetry")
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

    return r
