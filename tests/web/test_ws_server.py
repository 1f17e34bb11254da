"""WebSocket behaviour over a real uvicorn server (TestClient does not show what a real
server does with a close before accept: an HTTP 403)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import httpx
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from tests.conftest import free_port, wait_until


@pytest.fixture
def server(web_sessions, tmp_path) -> Iterator[str]:
    """The real app + ZenohBackend in a real uvicorn server on a free port; yields its port."""
    import uvicorn

    from soccer.web.app import create_app
    from soccer.web.service import WebSettings, ZenohBackend, app_config

    endpoint, web_session, _ = web_sessions
    settings = WebSettings(connect=[endpoint], db=tmp_path / "g.sqlite", port=free_port())
    backend = ZenohBackend(web_session, settings)
    srv = uvicorn.Server(uvicorn.Config(
        create_app(backend, app_config(settings)), host="127.0.0.1", port=settings.port,
        log_level="warning", ws="websockets", timeout_graceful_shutdown=1))  # fmt: skip
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    assert wait_until(lambda: srv.started, 20)
    yield str(settings.port)
    srv.should_exit = True
    thread.join(10)
    backend.close()


def ws_clients(port: str) -> float:
    text = httpx.get(f"http://127.0.0.1:{port}/metrics", timeout=10).text
    return float(next(ln.split()[1] for ln in text.splitlines()
                      if ln.startswith("soccer_web_ws_clients ")))  # fmt: skip


@pytest.mark.parametrize("spec", ["0-40", "0-99999999999", "abc", "1.0", "x" * 300])
def test_bad_filter_closes_with_1008_over_a_real_server(server, spec):
    with connect(f"ws://127.0.0.1:{server}/api/ws/telemetry?robots={spec}",
                 open_timeout=10) as ws:  # fmt: skip
        with pytest.raises(ConnectionClosed) as exc:
            ws.recv(timeout=10)
    assert exc.value.rcvd is not None and exc.value.rcvd.code == 1008, exc.value
    assert exc.value.rcvd.reason
    assert httpx.get(f"http://127.0.0.1:{server}/api/health", timeout=5).status_code == 200


def test_good_filter_streams_over_a_real_server(server, web_sessions):
    from tests.web.helpers import publish_telemetry

    _, _, peer = web_sessions
    with connect(f"ws://127.0.0.1:{server}/api/ws/telemetry?robots=2", open_timeout=10) as ws:
        ws.recv(timeout=10)  # snapshot
        deadline = time.monotonic() + 10
        got = None
        while got is None and time.monotonic() < deadline:
            publish_telemetry(peer, 1)
            publish_telemetry(peer, 2)
            try:
                got = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
        assert got is not None and '"id": 2' in got and '"id": 1' not in got


def test_departed_clients_are_noticed_while_no_telemetry_flows(server):
    for _ in range(5):
        with connect(f"ws://127.0.0.1:{server}/api/ws/telemetry", open_timeout=10) as ws:
            ws.recv(timeout=10)
    assert wait_until(lambda: ws_clients(server) == 0.0, 10), ws_clients(server)
    # an abrupt departure (TCP closed without a close frame) is noticed too
    ws = connect(f"ws://127.0.0.1:{server}/api/ws/telemetry", open_timeout=10)
    ws.recv(timeout=10)
    assert ws_clients(server) == 1.0
    ws.socket.close()
    assert wait_until(lambda: ws_clients(server) == 0.0, 10), ws_clients(server)


def test_foreign_host_websocket_is_refused(server):
    """DNS rebinding: the page's name resolves to us, its Host header stays foreign."""
    import socket

    sock = socket.create_connection(("127.0.0.1", int(server)), timeout=10)
    with pytest.raises((InvalidStatus, ConnectionClosed)):
        with connect(f"ws://evil.example:{server}/api/ws/telemetry", sock=sock,
                     open_timeout=10) as ws:  # fmt: skip
            ws.recv(timeout=10)
