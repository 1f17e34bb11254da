"""WebSocket telemetry: content, robot filter, bad filter, rate limit (real Zenoh in)."""

from __future__ import annotations

import json
import threading
import time

import pytest
from starlette.websockets import WebSocketDisconnect

from tests.conftest import wait_until
from tests.web.helpers import publish_telemetry


def _publisher(session, ids, rate_hz, stop):
    def run():
        while not stop.wait(1.0 / rate_hz):
            for rid in ids:
                publish_telemetry(session, rid)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_stream_carries_latest_telemetry_of_every_robot(web):
    publish_telemetry(web.peer, 0, x=0.4)
    publish_telemetry(web.peer, 9, x=0.9)
    assert wait_until(lambda: web.client.get("/api/robots/9").json()["seen"], 10)
    with web.client.websocket_connect("/api/ws/telemetry") as ws:
        first = json.loads(ws.receive_text())  # snapshot on connect
        assert first["type"] == "telemetry" and first["estop"] is False
        by_id = {r["id"]: r for r in first["robots"]}
        assert set(by_id) == {0, 9}
        assert by_id[9]["measured"] == [0.9, 0.25, 0.1]
        assert by_id[9]["reference"][0] == pytest.approx(0.93)
        assert by_id[9]["goal"] == [2.0, 2.0, 1.57] and by_id[9]["delay"] == 0.15
        publish_telemetry(web.peer, 9, x=1.1)
        nxt = json.loads(ws.receive_text())
        assert [r["id"] for r in nxt["robots"]] == [9]  # only what changed
        assert nxt["robots"][0]["measured"][0] == 1.1 and nxt["seq"] >= 1


def test_robot_filter(web):
    stop = threading.Event()
    t = _publisher(web.peer, (0, 1, 2, 3), 60.0, stop)
    try:
        with web.client.websocket_connect("/api/ws/telemetry?robots=1,3") as ws:
            seen: set[int] = set()
            for _ in range(10):
                seen |= {r["id"] for r in json.loads(ws.receive_text())["robots"]}
            assert seen == {1, 3}
    finally:
        stop.set()
        t.join(5)


def test_bad_filter_is_refused(web):
    with pytest.raises(WebSocketDisconnect) as exc:
        with web.client.websocket_connect("/api/ws/telemetry?robots=0-40") as ws:
            ws.receive_text()
    assert exc.value.code == 1008


def test_stream_is_rate_limited(web):
    """Telemetry at 200 Hz per robot in, at most ~30 frames a second out."""
    stop = threading.Event()
    t = _publisher(web.peer, (0, 1), 200.0, stop)
    try:
        with web.client.websocket_connect("/api/ws/telemetry") as ws:
            ws.receive_text()
            t0 = time.monotonic()
            n = 0
            while time.monotonic() - t0 < 1.5:
                json.loads(ws.receive_text())
                n += 1
            elapsed = time.monotonic() - t0
        assert n >= 3  # it does stream
        assert n <= 30.0 * elapsed + 3, (n, elapsed)  # never faster than the 30 Hz limit
        rx = web.client.get("/api/health").json()["telemetry_received"]
        assert rx > n  # many more messages came in than frames went out
    finally:
        stop.set()
        t.join(5)
