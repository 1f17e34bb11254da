"""Every REST endpoint and error case, against the real app over a real Zenoh router."""

from __future__ import annotations

import math
import threading
import time

import pytest
import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import fetch_goals, keys
from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.messages import Estop, Goal, RadioStats
from tests.conftest import wait_until
from tests.web.conftest import AUTH
from tests.web.helpers import feedback, publish_telemetry

GOAL = {"x": 2.0, "y": 2.0, "theta": math.pi / 2}


def robot(client, rid):
    return client.get(f"/api/robots/{rid}")


class Collector:
    """Zenoh subscriber recording (kind, key, payload) on a key expression."""

    def __init__(self, session, key):
        self.samples: list[tuple[str, str, bytes]] = []
        self._lock = threading.Lock()
        self.sub = session.declare_subscriber(key, self._on)

    def _on(self, s: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(s.kind), str(s.key_expr), s.payload.to_bytes()))

    def puts(self, cls):
        with self._lock:
            return [cls.model_validate_json(p) for k, _, p in self.samples if k.endswith("PUT")]

    def deletes(self):
        with self._lock:
            return [key for k, key, _ in self.samples if k.endswith("DELETE")]


# ---------- robots ----------
def test_robots_lists_configured_ids_and_robots_seen_on_zenoh(web):
    body = web.client.get("/api/robots").json()
    assert [r["robot_id"] for r in body["robots"]] == list(range(22))
    assert not any(r["seen"] for r in body["robots"])
    assert robot(web.client, 25).status_code == 404
    publish_telemetry(web.peer, 25)
    assert wait_until(lambda: robot(web.client, 25).status_code == 200, 10)
    ids = [r["robot_id"] for r in web.client.get("/api/robots").json()["robots"]]
    assert ids == [*range(22), 25]


def test_robot_shows_pose_state_controller_errors_delay_link(web):
    sent = publish_telemetry(web.peer, 3, x=0.7)
    bus.put(web.peer, keys.feedback(3), feedback(3, link=0.91))
    assert wait_until(lambda: robot(web.client, 3).json()["link_quality"] is not None
                      and robot(web.client, 3).json()["seen"], 10)
    r = robot(web.client, 3).json()
    assert r["pose"] == {"x": 0.7, "y": 0.25, "theta": 0.1}
    assert r["state"] == "tracking" and r["controller"] == "pfc-delay"
    assert r["tracking_error"] == sent.tracking_error and r["delay"] == sent.delay
    assert r["error"]["d"] == pytest.approx(0.034)
    assert r["link_quality"] == pytest.approx(0.91) and r["battery_v"] == pytest.approx(7.4)
    assert r["command"]["v"] == pytest.approx(0.4)
    assert r["telemetry_age"] >= 0.0


def test_unknown_robot_is_404(web):
    for rid in ["22", "31", "32", "-1", "1000000000000"]:
        for method, path in [("GET", ""), ("GET", "/telemetry"), ("PUT", "/goal"),
                             ("DELETE", "/goal"), ("GET", "/goal")]:
            r = web.client.request(method, f"/api/robots/{rid}{path}",
                                   json=GOAL if method == "PUT" else None)
            assert r.status_code == 404, (rid, method, path, r.text)
            assert "unknown robot" in r.json()["detail"]


def test_unknown_robot_wins_over_a_bad_body(web):
    assert web.client.put("/api/robots/30/goal", json={"x": 99}).status_code == 404
    assert web.client.put("/api/robots/3/goal", json={"x": 99}).status_code == 422


def test_non_integer_robot_id_is_422(web):
    assert web.client.get("/api/robots/abc").status_code == 422


# ---------- goals ----------
def test_put_goal_is_stored_published_and_served(web):
    col = Collector(web.peer, keys.ALL_GOALS)
    r = web.client.put("/api/robots/4/goal", json={**GOAL, "max_speed": 0.8,
                                                   "controller": "kanayama"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["robot_id"] == 4 and body["controller"] == "kanayama" and body["max_speed"] == 0.8
    assert wait_until(lambda: len(col.puts(Goal)) == 1, 10)
    g = col.puts(Goal)[0]
    assert (g.robot_id, g.x, g.y, g.controller) == (4, 2.0, 2.0, "kanayama")
    assert g.theta == pytest.approx(math.pi / 2)
    assert robot(web.client, 4).json()["goal"]["x"] == 2.0
    assert web.client.get("/api/robots/4/goal").json()["theta"] == pytest.approx(math.pi / 2)
    # a late-starting control instance gets it through the queryable
    assert fetch_goals(web.peer, [4])[4].controller == "kanayama"


def test_goal_theta_is_wrapped(web):
    r = web.client.put("/api/robots/1/goal", json={"x": 0.0, "y": 0.0, "theta": 4 * math.pi + 0.5})
    assert r.json()["theta"] == pytest.approx(0.5)
    r = web.client.put("/api/robots/1/goal", json={"x": 0.0, "y": 0.0, "theta": -math.pi})
    assert r.json()["theta"] == pytest.approx(math.pi)


def test_goal_on_the_allowed_edge_is_accepted(web):
    m = ROBOT_RADIUS_M
    for x, y in [(FIELD.x_min + m, FIELD.y_min + m), (FIELD.x_max - m, FIELD.y_max - m)]:
        assert web.client.put("/api/robots/0/goal", json={"x": x, "y": y}).status_code == 200


BAD_GOALS = [
        ({**GOAL, "x": FIELD.x_max}, "x", "less than or equal"),  # wall: robot would overlap it
        ({**GOAL, "x": FIELD.x_min - 1}, "x", "greater than or equal"),
        ({**GOAL, "y": FIELD.y_max - ROBOT_RADIUS_M / 2}, "y", "less than or equal"),
        ({**GOAL, "y": -50.0}, "y", "greater than or equal"),
        ({**GOAL, "controller": "magic"}, "controller", "'pid'"),
        ({**GOAL, "max_speed": 0.0}, "max_speed", "greater than"),
        ({**GOAL, "max_speed": 9.0}, "max_speed", "less than or equal"),
        ({"y": 1.0, "theta": 0.0}, "x", "required"),
        ({**GOAL, "colour": "red"}, "colour", "not permitted"),
        ({**GOAL, "x": "left"}, "x", "valid number"),
]


def test_bad_goal_is_422_with_reason(web):
    col = Collector(web.peer, keys.ALL_GOALS)
    for body, loc, words in BAD_GOALS:
        r = web.client.put("/api/robots/2/goal", json=body)
        assert r.status_code == 422, (body, r.text)
        detail = r.json()["detail"]
        assert any(d["loc"][-1] == loc and words in d["msg"] for d in detail), (body, detail)
    assert web.client.get("/api/robots/2/goal").status_code == 404  # nothing stored
    # positive signal: a valid goal published after the bad ones (same session, same
    # priority, so delivered in order) has arrived; no bad one came before it
    assert web.client.put("/api/robots/3/goal", json=GOAL).status_code == 200
    assert wait_until(lambda: [g.robot_id for g in col.puts(Goal)] == [3], 10), col.samples


def test_non_finite_goal_is_422(web):
    for field in ["x", "y", "theta", "max_speed"]:
        for literal in ["NaN", "Infinity", "-Infinity"]:
            parts = {"x": "1.0", "y": "1.0", "theta": "0.0", "max_speed": "1.0", field: literal}
            raw = "{" + ",".join(f'"{k}": {v}' for k, v in parts.items()) + "}"
            r = web.client.put("/api/robots/2/goal", content=raw,
                               headers={"Content-Type": "application/json"})
            assert r.status_code == 422, (field, literal, r.text)
            assert any(d["loc"][-1] == field for d in r.json()["detail"])
    assert web.client.get("/api/robots/2/goal").status_code == 404


def test_delete_goal_publishes_delete(web):
    col = Collector(web.peer, keys.ALL_GOALS)
    assert web.client.put("/api/robots/5/goal", json=GOAL).status_code == 200
    r = web.client.delete("/api/robots/5/goal")
    assert r.status_code == 204 and r.content == b""
    assert wait_until(lambda: col.deletes() == [keys.goal(5)], 10)
    assert web.client.get("/api/robots/5/goal").status_code == 404
    assert robot(web.client, 5).json()["goal"] is None
    assert fetch_goals(web.peer, [5], timeout_s=1.0) == {}
    assert web.client.delete("/api/robots/5/goal").status_code == 204  # idempotent


# ---------- e-stop ----------
def test_estop_post_and_delete_publish_on_zenoh(web):
    col = Collector(web.peer, keys.ESTOP)
    assert web.client.get("/api/estop").json()["active"] is False
    r = web.client.post("/api/estop", json={"reason": "ball in the crowd"})
    assert r.status_code == 200 and r.json()["active"] is True
    assert wait_until(lambda: any(e.active for e in col.puts(Estop)), 10)
    assert col.puts(Estop)[0].reason == "ball in the crowd"
    assert web.client.get("/api/estop").json()["active"] is True
    assert web.client.get("/api/health").json()["estop"] is True
    # late joiners can ask for the current e-stop state
    replies = bus.query(web.peer, keys.ESTOP, Estop, timeout_s=2.0)
    assert [e.active for _, e in replies] == [True]
    r = web.client.delete("/api/estop")
    assert r.status_code == 200 and r.json()["active"] is False
    assert wait_until(lambda: col.puts(Estop)[-1].active is False, 10)
    assert web.client.post("/api/estop").json()["active"] is True  # body is optional


def test_released_estop_is_not_repeated(web):
    """The repeat loop (service.main calls repeat_estop every estop_repeat_s) sends an
    active e-stop again, never a released one. A marker published after the repeats on
    the same session and priority arrives after them: the positive signal."""
    col = Collector(web.peer, "soccer/**")

    def warmed_up() -> bool:  # the subscriber has reached the e-stop publisher's routes
        web.backend.set_estop(False, "warm-up")
        return any(k == keys.ESTOP for _, k, _ in col.samples)

    assert wait_until(warmed_up, 10, poll_s=0.05)
    web.backend.set_estop(True, "t")
    web.backend.repeat_estop()
    web.backend.set_estop(False, "released")
    for _ in range(3):
        web.backend.repeat_estop()
    bus.put(web.backend.session, "soccer/test/marker", Estop(active=False, t=time.time()),
            priority=zenoh.Priority.REAL_TIME)  # fmt: skip
    assert wait_until(lambda: any(k == "soccer/test/marker" for _, k, _ in col.samples), 10)
    got = [Estop.model_validate_json(p) for _, k, p in col.samples if k == keys.ESTOP]
    got = [e for e in got if e.reason != "warm-up"]  # late warm-ups: before ours, by order
    assert [(e.active, e.reason) for e in got] == [(True, "t"), (True, "t"), (False, "released")]


def test_estop_from_another_publisher_is_reflected(web):
    bus.put(web.peer, keys.ESTOP, Estop(active=True, reason="referee", t=time.time()))
    assert wait_until(lambda: web.client.get("/api/estop").json()["active"], 10)
    assert web.client.get("/api/estop").json()["reason"] == "referee"


def test_estop_reason_too_long_is_422(web):
    assert web.client.post("/api/estop", json={"reason": "x" * 501}).status_code == 422


# ---------- telemetry history ----------
def test_telemetry_history_window(web):
    now = time.time()
    for k in range(40):  # 4 s of history, 10 Hz, oldest first
        publish_telemetry(web.peer, 6, t=now - 4.0 + 0.1 * k, x=0.01 * k)
    assert wait_until(lambda: len(web.client.get(
        "/api/robots/6/telemetry?seconds=30").json()["columns"]["t"]) == 40, 10)
    cols = web.client.get("/api/robots/6/telemetry?seconds=2").json()["columns"]
    assert 18 <= len(cols["t"]) <= 21  # the last ~2 s (edge depends on when we ask)
    assert cols["t"] == sorted(cols["t"]) and cols["state"][0] == "tracking"
    assert cols["x"][-1] == pytest.approx(0.39) and cols["delay"][0] == pytest.approx(0.15)
    assert set(cols) >= {"ref_x", "e_d", "tracking_error", "v", "omega"}
    empty = web.client.get("/api/robots/7/telemetry?seconds=5").json()["columns"]
    assert empty["t"] == []


def test_telemetry_bad_seconds_is_422(web):
    for seconds in ["0", "-1", "31", "nan", "inf", "soon"]:
        r = web.client.get(f"/api/robots/6/telemetry?seconds={seconds}")
        assert r.status_code == 422, seconds


def test_malformed_zenoh_payload_is_dropped_not_fatal(web):
    web.peer.put(keys.telemetry(8), b'{"robot_id": 8, "nonsense": true}')
    web.peer.put(keys.telemetry(8), b"\xff\x00")
    publish_telemetry(web.peer, 8)
    assert wait_until(lambda: robot(web.client, 8).json()["seen"], 10)
    assert web.client.get("/api/health").json()["telemetry_received"] == 1


# ---------- health, metrics, docs, dashboard ----------
def test_health_reports_liveliness_and_lag(web):
    token = web.peer.liveliness().declare_token(keys.alive("control", "field-a"))

    def control():
        return [s for s in web.client.get("/api/health").json()["services"]
                if s["key"] == "soccer/alive/control/field-a"]

    assert wait_until(lambda: control() and control()[0]["alive"], 10)
    publish_telemetry(web.peer, 0, t=time.time() - 0.2)
    assert wait_until(lambda: control()[0]["lag_s"] is not None, 10)
    h = web.client.get("/api/health").json()
    assert h["status"] == "ok" and h["lag_s"]["control"] >= 0.2
    assert h["pose_delay_s"] == pytest.approx(0.15)
    token.undeclare()
    assert wait_until(lambda: not control()[0]["alive"], 10)


def test_health_lists_robot_claims_apart_from_services(web):
    tokens = [web.peer.liveliness().declare_token(k)
              for k in (keys.claim(3), keys.claim_holder(3, "field-b"))]

    def claims():
        return web.client.get("/api/health").json()["robot_claims"]

    assert wait_until(lambda: claims() == {"3": "field-b"}, 10)
    services = web.client.get("/api/health").json()["services"]
    assert not [s for s in services if s["service"] == "control-robot"]
    for t in tokens:
        t.undeclare()
    assert wait_until(lambda: claims() == {}, 10)


def test_metrics_are_prometheus_text(web):
    web.client.put("/api/robots/0/goal", json=GOAL)
    web.client.get("/api/robots/99")
    text = web.client.get("/metrics").text
    assert "# TYPE soccer_web_goal_put_seconds histogram" in text
    assert "soccer_web_goal_put_seconds_count 1.0" in text
    assert 'soccer_web_http_requests_total{route="/api/robots/{robot_id}",status="404"} 1.0' in text


def test_docs_openapi_and_dashboard_are_served(web):
    assert "swagger" in web.client.get("/docs").text.lower()
    paths = web.client.get("/openapi.json").json()["paths"]
    assert {"/api/robots", "/api/robots/{robot_id}/goal", "/api/estop", "/api/health"} <= set(paths)
    page = web.client.get("/")
    assert page.status_code == 200 and '<canvas id="field"' in page.text
    assert "WebSocket" in web.client.get("/static/app.js").text
    f = web.client.get("/api/field").json()
    assert f["x_max"] == FIELD.x_max and "pfc-delay" in f["controllers"]


def test_a_wrong_method_is_405_with_every_allowed_method(web):
    """Allow lists the methods of every route of the path, in whichever router it is."""
    for method, path, allow in [("PATCH", "/api/robots/1/goal", "DELETE, GET, PUT"),
                                ("POST", "/api/robots", "GET"),
                                ("PUT", "/api/estop", "DELETE, GET, POST"),
                                ("POST", "/api/vision/0/frame", "GET"),
                                ("POST", "/", "GET")]:
        r = web.client.request(method, path, json={})
        assert r.status_code == 405, (method, path, r.text)
        assert r.headers["allow"] == allow, (method, path)


# ---------- auth ----------
MUTATIONS = [("PUT", "/api/robots/1/goal", GOAL), ("DELETE", "/api/robots/1/goal", None),
             ("POST", "/api/estop", {}), ("DELETE", "/api/estop", None)]


def test_mutations_need_the_bearer_token(web_auth):
    c = web_auth.client
    for method, path, body in MUTATIONS:
        for headers in [{}, {"Authorization": "Bearer wrong"}, {"Authorization": "Basic czNjcmV0"},
                        {"Authorization": "Bearer s3cret-token-and-more"}]:
            r = c.request(method, path, json=body, headers=headers)
            assert r.status_code == 401, (method, path, headers, r.text)
            assert r.headers.get("www-authenticate") == "Bearer"
    assert c.get("/api/estop").json()["active"] is False  # nothing happened
    assert c.get("/api/robots/1/goal").status_code == 404
    for method, path, body in MUTATIONS:
        r = c.request(method, path, json=body, headers=AUTH)
        assert r.status_code in (200, 204), (method, path, r.text)
    assert c.get("/api/estop").json()["active"] is False  # POST then DELETE went through


def test_reads_need_no_token(web_auth):
    for path in ["/api/robots", "/api/robots/1", "/api/health", "/api/estop", "/metrics",
                 "/api/robots/1/telemetry", "/"]:
        assert web_auth.client.get(path).status_code == 200, path


def test_cors_is_off_by_default(web):
    r = web.client.options("/api/robots", headers={"Origin": "http://evil.example",
                                                   "Access-Control-Request-Method": "GET"})
    assert "access-control-allow-origin" not in r.headers
    r = web.client.get("/api/robots", headers={"Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_health_shows_the_radio_link_state_from_radio_stats(web):
    # issue 13 item 1: a radio whose sends fail says so in soccer/radio/stats; /api/health
    # (503, `missing: ["radio link"]`) and the dashboard's chip show it
    from soccer.kernel.messages import RadioStats

    def stats(up: bool) -> RadioStats:
        return RadioStats(t=time.time(), link="udp://simbot:47300", packets_sent=5,
                          packets_received=0, corrupt=0, robots=[], link_up=up,
                          send_errors=0 if up else 5, link_errors={} if up else {"EINVAL": 5},
                          link_error=None if up else "EINVAL: sendto: [Errno 22] Invalid argument")

    bus.put(web.peer, keys.RADIO_STATS, stats(False))
    link = lambda: web.client.get("/api/health").json()["radio_link"]  # noqa: E731
    assert wait_until(lambda: link() is not None and link()["up"] is False, 10)
    assert link()["send_errors"] == 5 and "EINVAL" in link()["error"]
    assert link()["link"] == "udp://simbot:47300"
    r = web.client.get("/api/health")
    assert r.status_code == 503 and "radio link" in r.json()["missing"]
    bus.put(web.peer, keys.RADIO_STATS, stats(True))
    assert wait_until(lambda: link()["up"] is True, 10)
    assert web.client.get("/api/health").status_code == 200


def test_health_shows_radio_stats_link(web):
    from soccer.kernel.messages import RadioStats

    bus.put(web.peer, keys.RADIO_STATS, RadioStats(
        t=time.time(), link="udp://127.0.0.1:47300", packets_sent=1, packets_received=1,
        corrupt=0, robots=[]))  # fmt: skip
    link = lambda: web.client.get("/api/health").json()["radio_link"]  # noqa: E731
    assert wait_until(lambda: link() is not None, 10)
    assert link()["up"] is True and link()["link"] == "udp://127.0.0.1:47300"
