"""schemathesis against the app's own OpenAPI schema: no 5xx, responses match the schema.

The app runs with an API token and a real Zenoh backend (module-scoped router);
schemathesis sends the bearer token, and its auth checks also try without it.
Bounded: SCHEMATHESIS_EXAMPLES examples per operation (default 25).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from tests.conftest import free_port, wait_until
from tests.web.conftest import AUTH, TOKEN

EXAMPLES = int(os.environ.get("SCHEMATHESIS_EXAMPLES", "25"))


class _SchemaOnly:
    """Enough of a backend to build the app's OpenAPI document at import time."""

    def __init__(self) -> None:
        from soccer.web.state import WebState

        self.state = WebState()


def _openapi() -> dict:
    from soccer.web.app import AppConfig, create_app

    return create_app(_SchemaOnly(), AppConfig(api_token=TOKEN)).openapi()  # type: ignore[arg-type]


# schemathesis.pytest.from_fixture does not work with pytest 9, so the schema is the app's
# document built at import; the requests go over HTTP to the live app (uvicorn, real
# Zenoh) from `live_app`.
schema = schemathesis.openapi.from_dict(_openapi())


@pytest.fixture(scope="module")
def live_app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    from soccer.fabric import bus, router
    from soccer.web.app import AppConfig, create_app
    from soccer.web.service import WebSettings, ZenohBackend

    rt = router.BackgroundRouter()
    endpoint = rt.endpoint
    db = Path(tmp_path_factory.mktemp("st")) / "goals.sqlite"
    session = bus.open_session([endpoint])
    backend = ZenohBackend(session, WebSettings(connect=[endpoint], db=db))
    app = create_app(backend, AppConfig(api_token=TOKEN))
    assert app.openapi() == schema.raw_schema  # the same document the cases come from
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=free_port(),
                                           log_level="warning", lifespan="on"))
    ut = threading.Thread(target=server.run, daemon=True)
    ut.start()
    assert wait_until(lambda: server.started, 30)
    yield f"http://127.0.0.1:{server.config.port}"
    server.should_exit = True
    ut.join(10)
    backend.close()
    session.close()
    rt.stop()


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
def test_api_conforms_to_its_schema(case, live_app):
    case.call_and_validate(base_url=live_app, headers=AUTH)
