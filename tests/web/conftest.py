"""Web fixtures: the real app over a real Zenoh router, in-process (TestClient)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

TOKEN = "s3cret-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@dataclass
class WebEnv:
    client: object  # fastapi.testclient.TestClient
    backend: object  # web.service.ZenohBackend
    peer: object  # a second zenoh session: plays the other services
    endpoint: str
    db: Path


def _make(router_endpoint: str, db: Path, token: str | None, robots: int = 22) -> Iterator[WebEnv]:
    from fastapi.testclient import TestClient

    from host import bus
    from web.app import AppConfig, create_app
    from web.service import WebSettings, ZenohBackend

    settings = WebSettings(connect=[router_endpoint], db=db, robots=robots, history_s=30.0)
    web_session = bus.open_session([router_endpoint])
    peer = bus.open_session([router_endpoint])
    backend = ZenohBackend(web_session, settings)
    app = create_app(backend, AppConfig(api_token=token, history_s=settings.history_s))
    with TestClient(app) as client:
        yield WebEnv(client, backend, peer, router_endpoint, db)
    backend.close()
    peer.close()
    web_session.close()


@pytest.fixture
def web(router_endpoint: str, tmp_path: Path) -> Iterator[WebEnv]:
    """No API token (the loopback default)."""
    yield from _make(router_endpoint, tmp_path / "goals.sqlite", None)


@pytest.fixture
def web_auth(router_endpoint: str, tmp_path: Path) -> Iterator[WebEnv]:
    """SOCCER_API_TOKEN set: mutating endpoints need the bearer token."""
    yield from _make(router_endpoint, tmp_path / "goals.sqlite", TOKEN)
