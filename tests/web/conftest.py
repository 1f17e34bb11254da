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
    backend: object  # soccer.web.service.ZenohBackend
    peer: object  # a second zenoh session: plays the other services
    endpoint: str
    db: Path


def _make(sessions: tuple[str, object, object], db: Path, token: str | None,
          robots: int = 22) -> Iterator[WebEnv]:
    from fastapi.testclient import TestClient

    from soccer.web.app import AppConfig, create_app
    from soccer.web.service import WebSettings, ZenohBackend

    endpoint, web_session, peer = sessions
    settings = WebSettings(connect=[endpoint], db=db, robots=robots, history_s=30.0)
    backend = ZenohBackend(web_session, settings)  # type: ignore[arg-type]
    app = create_app(backend, AppConfig(api_token=token, history_s=settings.history_s,
                                        allowed_hosts=["testserver"]))
    with TestClient(app, base_url="http://127.0.0.1") as client:
        yield WebEnv(client, backend, peer, endpoint, db)
    backend.close()


@pytest.fixture(scope="module")
def web_router() -> Iterator[str]:
    """One real Zenoh router per test module (each test still gets fresh sessions/state)."""
    from soccer.fabric import router

    r = router.BackgroundRouter()
    yield r.endpoint
    r.stop()


@pytest.fixture(scope="module")
def web_sessions(web_router: str) -> Iterator[tuple[str, object, object]]:
    """(endpoint, the web's session, a peer session playing the other services)."""
    from soccer.fabric import bus

    web_session, peer = bus.open_session([web_router]), bus.open_session([web_router])
    yield web_router, web_session, peer
    peer.close()
    web_session.close()


@pytest.fixture
def web(web_sessions: tuple[str, object, object], tmp_path: Path) -> Iterator[WebEnv]:
    """No API token (the loopback default). Fresh backend, state and goal store per test."""
    yield from _make(web_sessions, tmp_path / "goals.sqlite", None)


@pytest.fixture
def web_auth(web_sessions: tuple[str, object, object], tmp_path: Path) -> Iterator[WebEnv]:
    """SOCCER_API_TOKEN set: mutating endpoints need the bearer token."""
    yield from _make(web_sessions, tmp_path / "goals.sqlite", TOKEN)
