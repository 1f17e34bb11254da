"""Telemetry out: Prometheus metrics and the WebSocket broadcaster (one frame per tick).

Each frame is encoded once and shared by every unfiltered client; a client's task
pair (`_stream` + `_until_disconnect`) ends as soon as either the client leaves or a
send fails, so departed clients are noticed even while no telemetry flows.
"""

import asyncio
import json
import time
from functools import partial
from typing import Any

from fastapi import WebSocket
from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from soccer.web.state import WebState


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


def _newer(bc: "Broadcaster", seq: int) -> bool:
    return bc.seq > seq


async def until_disconnect(ws: WebSocket) -> None:
    """Returns when the client goes away (clients send nothing we need; read and drop),
    so a departed client is noticed even while no telemetry flows."""
    while True:
        msg = await ws.receive()
        if msg["type"] == "websocket.disconnect":
            return


async def stream(ws: WebSocket, bc: Broadcaster, state: WebState, ids: set[int] | None,
                  metrics: Metrics) -> None:  # fmt: skip
    seq = bc.seq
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
