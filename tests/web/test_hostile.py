"""Hostile and odd input (issue 14, Web): every case gets a clear 4xx, never a 5xx.

The table in docs/web.md ("Bad input") lists these cases with what each gets."""

from __future__ import annotations

import json

import pytest

from soccer.fabric.bus import keys
from tests.conftest import wait_until
from tests.web.conftest import AUTH
from tests.web.test_api import GOAL, Collector

SURROGATE_BODIES = [
    '{"x": 1, "y": 0.5, "controller": "\\ud800"}',
    '{"x": "\\ud800", "y": 0.5}',
    '{"x": 1, "y": 0.5, "\\ud800": 1}',
    '{"x": 1, "y": 0.5, "\\udfff\\ud800": "\\ud800"}',
]
JSON = {"Content-Type": "application/json"}


def put_raw(client, body, headers=JSON, rid=1):
    return client.put(f"/api/robots/{rid}/goal", content=body, headers=headers)


# ---------- item 2: lone surrogates ----------
@pytest.mark.parametrize("body", SURROGATE_BODIES)
def test_lone_surrogates_in_a_goal_are_422_not_500(web, body):
    r = put_raw(web.client, body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["msg"]
    assert web.client.get("/api/robots/1/goal").status_code == 404  # nothing stored
    assert web.client.get("/api/health").status_code == 200  # same connection still works


def test_lone_surrogate_estop_reason_is_422(web):
    r = web.client.post("/api/estop", content='{"reason": "\\ud800"}', headers=JSON)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "reason"]
    assert web.client.get("/api/estop").json()["active"] is False


# ---------- item 3: body limit, auth first, small error bodies ----------
def test_big_body_without_token_is_401_before_reading(web_auth):
    r = web_auth.client.put("/api/robots/1/goal", content=b"x" * 5_000_000, headers=JSON)
    assert r.status_code == 401


def test_body_over_the_limit_is_413(web_auth):
    padded = json.dumps(GOAL) + " " * 20_000
    r = put_raw(web_auth.client, padded, headers={**JSON, **AUTH})
    assert r.status_code == 413, r.text
    assert web_auth.client.get("/api/robots/1/goal").status_code == 404


def test_chunked_body_over_the_limit_is_413(web_auth):
    def chunks():
        yield b'{"x": 1, "y": 1, "pad": "'
        for _ in range(100):
            yield b"y" * 1000
        yield b'"}'

    r = web_auth.client.put("/api/robots/1/goal", content=chunks(), headers={**JSON, **AUTH})
    assert r.status_code == 413, r.text


def test_error_bodies_are_small_and_do_not_echo_input(web):
    big = "z" * 15_000
    r = put_raw(web.client, json.dumps({"x": big, "y": 1.0}))
    assert r.status_code == 422 and len(r.content) < 2000, len(r.content)
    assert "zzzzzzzzzzzzzzzzzzzz" not in r.text
    many = json.dumps({**GOAL, **{f"k{i}": 0 for i in range(1000)}})
    r = put_raw(web.client, many)
    assert r.status_code == 422 and len(r.content) < 4000, len(r.content)
    body = r.json()
    assert len(body["detail"]) == 10 and body["more_errors"] == 990


def test_non_json_body_is_400(web):
    for raw in ["not json", '{"x": 1,', "\x00\x01"]:
        r = put_raw(web.client, raw)
        assert r.status_code == 400, (raw, r.text)
        assert r.json() == {"detail": "the body is not valid JSON"}


def test_deeply_nested_json_is_4xx(web):
    r = put_raw(web.client, "[" * 8000 + "]" * 8000)
    assert 400 <= r.status_code < 500, r.status_code


# ---------- item 7: cross-site requests, DNS rebinding, JSON only ----------
def test_cross_site_estop_is_refused(web):
    col = Collector(web.peer, keys.ESTOP)
    r = web.client.post("/api/estop", content="x", headers={
        "Origin": "http://evil.example", "Content-Type": "text/plain"})
    assert r.status_code == 403, r.text
    r = web.client.post("/api/estop", json={}, headers={"Origin": "http://evil.example"})
    assert r.status_code == 403
    r = web.client.post("/api/estop", json={}, headers={"Origin": "null"})
    assert r.status_code == 403
    assert web.client.get("/api/estop").json()["active"] is False
    # same origin (the dashboard) is fine, and proves the collector works
    r = web.client.post("/api/estop", json={}, headers={"Origin": "http://127.0.0.1"})
    assert r.status_code == 200
    assert wait_until(lambda: len(col.samples) >= 1, 10)
    from soccer.kernel.messages import Estop

    assert all(e.active for e in col.puts(Estop)) and len(col.puts(Estop)) == 1


def test_text_plain_body_is_415(web):
    r = web.client.post("/api/estop", content='{"reason": "x"}',
                        headers={"Content-Type": "text/plain"})
    assert r.status_code == 415, r.text
    r = web.client.put("/api/robots/1/goal", content=json.dumps(GOAL),
                       headers={"Content-Type": "application/x-www-form-urlencoded"})
    assert r.status_code == 415
    assert web.client.get("/api/estop").json()["active"] is False
    assert web.client.post("/api/estop").status_code == 200  # no body at all is fine


@pytest.mark.parametrize("host", ["evil.example:8000", "evil.example", "127.0.0.1.evil.example",
                                  "", "[::1", "localhost:abc"])  # fmt: skip
def test_foreign_host_is_400(web, host):
    r = web.client.put("/api/robots/1/goal", json=GOAL, headers={"Host": host})
    assert r.status_code == 400, (host, r.text)
    assert web.client.get("/api/robots", headers={"Host": host}).status_code == 400
    assert web.client.get("/api/robots/1/goal").status_code == 404


@pytest.mark.parametrize("host", ["127.0.0.1:8000", "localhost", "LOCALHOST:1", "[::1]:8000",
                                  "127.3.4.5"])  # fmt: skip
def test_loopback_hosts_are_served(web, host):
    assert web.client.get("/api/robots", headers={"Host": host}).status_code == 200


# ---------- item 8: robot ids, theta, schema bounds ----------
@pytest.mark.parametrize("rid", ["1.0", "01", "+1", "1e0", "0x1", " 1"])
def test_robot_id_has_one_spelling(web, rid):
    r = web.client.get(f"/api/robots/{rid}")
    assert r.status_code == 422, (rid, r.text)
    r = web.client.put(f"/api/robots/{rid}/goal", json=GOAL)
    assert r.status_code == 422
    assert web.client.get("/api/robots/1/goal").status_code == 404


def test_theta_bounds_and_default_are_as_documented(web):
    assert put_raw(web.client, '{"x": 1, "y": 1, "theta": 1e6}').status_code == 200
    assert put_raw(web.client, '{"x": 1, "y": 1, "theta": 1.0000001e6}').status_code == 422
    r = put_raw(web.client, '{"x": 1, "y": 1}')
    assert r.status_code == 200 and r.json()["theta"] == 0.0


def test_schema_states_robot_id_bounds_and_message_shapes(web):
    spec = web.client.get("/openapi.json").json()
    comps = spec["components"]["schemas"]
    rid = comps["GoalOut"]["properties"]["robot_id"]
    assert rid["minimum"] == 0 and rid["exclusiveMaximum"] == 32, rid
    assert comps["RobotOut"]["properties"]["robot_id"]["exclusiveMaximum"] == 32
    # the REST shapes are the message schemas (soccer.kernel.messages), not copies
    assert "Pose2D" in comps and "PoseError" in comps and "Command" in comps
    assert "PoseOut" not in comps and "CommandOut" not in comps
    theta = comps["GoalIn"]["properties"]["theta"]
    assert theta["maximum"] == 1e6 and theta["default"] == 0.0


# ---------- item 9 and 6: headers ----------
def test_security_headers(web):
    for path in ["/", "/api/robots", "/docs", "/static/app.js", "/api/robots/99"]:
        h = web.client.get(path).headers
        assert h["x-content-type-options"] == "nosniff", path
        assert h["referrer-policy"] == "no-referrer"
        csp = dict(d.strip().split(" ", 1) for d in h["content-security-policy"].split(";"))
        assert csp["frame-ancestors"] == "'none'" and csp["script-src"] == "'self'", path
        assert csp["default-src"] == "'self'" and csp["object-src"] == "'none'"
    for path in ["/api/robots", "/api/health", "/metrics", "/openapi.json"]:
        assert web.client.get(path).headers["cache-control"] == "no-store", path


def test_docs_work_offline(web):
    page = web.client.get("/docs")
    assert page.status_code == 200
    srcs = [part.split('"')[1] for part in page.text.split('src=')[1:]]
    srcs += [part.split('"')[1] for part in page.text.split('href=')[1:]]
    assert srcs and all(s.startswith("/") for s in srcs), srcs  # nothing from a CDN
    assert "<script>" not in page.text  # no inline script: the CSP holds
    for s in srcs:
        r = web.client.get(s)
        assert r.status_code == 200 and len(r.content) > 100, s
    assert "SwaggerUIBundle" in web.client.get("/static/docs/swagger-ui-bundle.js").text


def test_dashboard_writes_no_untrusted_text_as_html(web):
    js = web.client.get("/static/app.js").text
    assert "innerHTML" not in js
    html = web.client.get("/").text
    assert "<script>" not in html and "style=" not in html


# ---------- item 9: health 503 ----------
def test_health_is_503_while_a_required_service_is_missing(web_sessions, tmp_path):
    from fastapi.testclient import TestClient

    from soccer.web.app import AppConfig, create_app
    from soccer.web.service import WebSettings, ZenohBackend

    endpoint, web_session, peer = web_sessions
    backend = ZenohBackend(web_session, WebSettings(connect=[endpoint], db=tmp_path / "g.db"))
    app = create_app(backend, AppConfig(required_services=["control"],
                                        allowed_hosts=["testserver"]))  # fmt: skip
    try:
        with TestClient(app) as c:
            r = c.get("/api/health")
            assert r.status_code == 503, r.text
            assert r.json()["status"] == "degraded"
            assert r.json()["missing"] == ["service control"]
            token = peer.liveliness().declare_token(keys.alive("control", "h"))
            assert wait_until(lambda: c.get("/api/health").status_code == 200, 10)
            assert c.get("/api/health").json()["missing"] == []
            token.undeclare()
            assert wait_until(lambda: c.get("/api/health").status_code == 503, 10)
    finally:
        backend.close()


def test_health_is_503_without_a_router(tmp_path):
    from fastapi.testclient import TestClient

    from soccer.fabric import bus
    from soccer.web.app import AppConfig, create_app
    from soccer.web.service import WebSettings, ZenohBackend

    dead = f"tcp/127.0.0.1:{bus.free_port()}"
    with bus.open_session([dead]) as session:
        backend = ZenohBackend(session, WebSettings(connect=[dead], db=tmp_path / "g.db"))
        try:
            with TestClient(create_app(backend, AppConfig(allowed_hosts=["testserver"]))) as c:
                r = c.get("/api/health")
                assert r.status_code == 503 and r.json()["missing"] == ["zenoh router"]
        finally:
            backend.close()
