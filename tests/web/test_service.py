"""`soccer-host web` as a real process: bind policy, readiness, persistence, e-stop repeat."""

from __future__ import annotations

import time

import httpx

from soccer.fabric import bus
from soccer.fabric.bus import fetch_goals, keys
from soccer.kernel.messages import Estop
from tests.conftest import free_port, wait_until


def _start(procs, endpoint, db, port, env=None, *extra):
    return procs("web", "--port", str(port), "--connect", endpoint, "--db", str(db), *extra,
                 env=env)


def test_refuses_non_loopback_without_token(procs, tmp_path):
    p = procs("web", "--host", "0.0.0.0", "--port", str(free_port()), "--db",
              str(tmp_path / "g.sqlite"), env={"SOCCER_API_TOKEN": ""})
    assert p.p.wait(30) == 2
    out = p.output()
    assert "refusing to bind '0.0.0.0' without SOCCER_API_TOKEN" in out, out


def test_goals_survive_a_restart_and_reach_late_joiners(procs, router_endpoint, session,
                                                         tmp_path):
    db, port = tmp_path / "goals.sqlite", free_port()
    url = f"http://127.0.0.1:{port}"
    web = _start(procs, router_endpoint, db, port)
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web.output()
    r = httpx.put(f"{url}/api/robots/7/goal", json={"x": 1.5, "y": 1.0, "theta": 0.3,
                                                     "controller": "pfc"}, timeout=10)
    assert r.status_code == 200, r.text
    assert web.stop() == 0
    assert wait_until(lambda: not bus.alive_tokens(session, keys.alive("web", "0")), 10)
    assert fetch_goals(session, timeout_s=0.5) == {}  # nobody serves goals now

    web2 = _start(procs, router_endpoint, db, port)
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web2.output()
    # restored, shown, but served to late joiners only once armed (start disarmed,
    # issue 13 item 2: this test used to expect it served at once)
    assert httpx.get(f"{url}/api/robots/7/goal", timeout=10).json()["theta"] == 0.3
    assert httpx.post(f"{url}/api/goals/arm", timeout=10).json()["armed"][0]["robot_id"] == 7
    goals = fetch_goals(session, [7])
    assert goals[7].x == 1.5 and goals[7].controller == "pfc"


def test_active_estop_is_repeated_and_token_is_enforced(procs, router_endpoint, session,
                                                        tmp_path):
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    web = _start(procs, router_endpoint, tmp_path / "g.sqlite", port,
                 {"SOCCER_API_TOKEN": "tok"})
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web.output()
    seen: list[Estop] = []
    sub = bus.subscribe(session, keys.ESTOP, Estop, lambda _k, m: seen.append(m))
    assert httpx.post(f"{url}/api/estop", timeout=10).status_code == 401
    r = httpx.post(f"{url}/api/estop", json={"reason": "test"}, timeout=10,
                   headers={"Authorization": "Bearer tok"})
    assert r.status_code == 200
    assert wait_until(lambda: len([e for e in seen if e.active]) >= 3, 20)  # re-published
    httpx.delete(f"{url}/api/estop", headers={"Authorization": "Bearer tok"}, timeout=10)
    assert wait_until(lambda: seen[-1].active is False, 10)
    sub.undeclare()
    # that a released e-stop is not repeated is shown with a positive signal in
    # tests/web/test_api.py::test_released_estop_is_not_repeated


def test_config_file_is_read(procs, tmp_path):
    cfg = tmp_path / "web.toml"
    cfg.write_text(f'[web]\nhost = "192.0.2.10"\nport = {free_port()}\n')
    p = procs("web", "--config", str(cfg), "--db", str(tmp_path / "g.sqlite"),
              env={"SOCCER_API_TOKEN": ""})
    assert p.p.wait(30) == 2
    assert "refusing to bind '192.0.2.10'" in p.output()


# ---------- issue 14 item 5: a corrupt goal store ----------
def _corrupt_stores(tmp_path):
    import sqlite3

    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"this is not a database\n" * 100)
    good = tmp_path / "good.sqlite"
    db = sqlite3.connect(good)
    db.execute("CREATE TABLE goals (robot_id INTEGER PRIMARY KEY, json TEXT)")
    db.executemany("INSERT INTO goals VALUES (?, ?)", [(i, "{}" * 2000) for i in range(30)])
    db.commit()
    db.close()
    truncated = tmp_path / "truncated.sqlite"
    truncated.write_bytes(good.read_bytes()[:3000])
    return [garbage, truncated]


def test_corrupt_goal_store_is_one_configuration_error(procs, tmp_path):
    for path in _corrupt_stores(tmp_path):
        p = procs("web", "--port", str(free_port()), "--db", str(path),
                  "--connect", "tcp/127.0.0.1:9", name=path.stem)
        assert p.p.wait(60) == 2, p.output()
        out = p.output()
        lines = [ln for ln in out.splitlines() if ln.strip()]
        assert "Traceback" not in out, out
        errors = [ln for ln in lines if ln.startswith("configuration error:")]
        assert len(errors) == 1 and str(path) in errors[0], out


# ---------- issue 14 item 4: departed WebSocket clients, SIGTERM within 1 s ----------
def test_departed_ws_clients_are_noticed_and_sigterm_is_quick(procs, router_endpoint, session,
                                                              tmp_path):
    import signal

    from websockets.sync.client import connect

    port = free_port()
    web = _start(procs, router_endpoint, tmp_path / "g.sqlite", port)
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web.output()
    url = f"http://127.0.0.1:{port}"
    for _ in range(5):
        with connect(f"ws://127.0.0.1:{port}/api/ws/telemetry", open_timeout=10) as ws:
            assert '"telemetry"' in ws.recv(timeout=10)  # the snapshot: the client was served

    def clients() -> float:
        text = httpx.get(f"{url}/metrics", timeout=10).text
        return float(next(ln.split()[1] for ln in text.splitlines()
                          if ln.startswith("soccer_web_ws_clients ")))  # fmt: skip

    assert wait_until(lambda: clients() == 0.0, 10), clients()
    live = connect(f"ws://127.0.0.1:{port}/api/ws/telemetry", open_timeout=10)
    live.recv(timeout=10)
    assert clients() == 1.0
    t0 = time.monotonic()
    web.p.send_signal(signal.SIGTERM)
    code = web.p.wait(10)
    took = time.monotonic() - t0
    live.close()
    print(f"SIGTERM -> exit with 1 live and 5 departed WebSocket clients: {took:.2f} s")
    assert code == 0, web.output()
    assert took < 3.0, took  # docs/web.md: measured ~0.5 s; docker's grace period is 10 s


# ---------- issue 13 item 2: start disarmed ----------
def test_restart_restores_goals_disarmed_and_control_does_not_move(procs, router_endpoint,
                                                                   session, tmp_path):
    import numpy as np

    from tests.control.harness import PlantHarness
    from tests.control.test_service import Telemetries

    db, port = tmp_path / "goals.sqlite", free_port()
    url = f"http://127.0.0.1:{port}"
    web = _start(procs, router_endpoint, db, port)
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web.output()
    goal = {"x": 1.0, "y": 0.5, "theta": 0.0}
    assert httpx.put(f"{url}/api/robots/0/goal", json=goal, timeout=10).json()["armed"] is True
    assert web.stop() == 0
    assert wait_until(lambda: not bus.alive_tokens(session, keys.alive("web", "0")), 10)

    web2 = _start(procs, router_endpoint, db, port)
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web2.output()
    shown = httpx.get(f"{url}/api/robots/0/goal", timeout=10).json()
    assert (shown["x"], shown["y"], shown["armed"]) == (1.0, 0.5, False)
    assert httpx.get(f"{url}/api/robots/0", timeout=10).json()["goal"]["armed"] is False
    assert httpx.get(f"{url}/api/health", timeout=10).json()["goals_disarmed"] == [0]
    assert fetch_goals(session, [0], timeout_s=1.0) == {}  # not served to control

    tel = Telemetries(session)
    h = PlantHarness(router_endpoint, [0], np.zeros((1, 3)), delay_s=0.05).start()
    try:
        control = procs("control", "--robots", "0", "--connect", router_endpoint,
                        "--instance", "dis", name="control")  # fmt: skip
        # control's alive token comes after its goal fetch: from here it knows all it will
        assert bus.wait_alive(session, keys.alive("control", "dis"), 60), control.output()
        assert wait_until(lambda: len([m for m in tel.of(0) if m.measured]) >= 30, 20)
        assert all(m.goal is None and m.state == "idle" for m in tel.of(0)), tel.of(0)[-1]
        assert float(np.hypot(*h.pose_of(0)[:2])) < 0.005, h.pose_of(0)
        # the operator arms it: now it drives
        r = httpx.post(f"{url}/api/robots/0/goal/arm", timeout=10)
        assert r.status_code == 200 and r.json()["armed"] is True
        assert wait_until(lambda: tel.of(0)[-1].state == "tracking", 15), control.output()
        assert wait_until(lambda: float(np.hypot(*h.pose_of(0)[:2])) > 0.05, 15)
        assert fetch_goals(session, [0])[0].x == 1.0
        assert httpx.get(f"{url}/api/health", timeout=10).json()["goals_disarmed"] == []
    finally:
        h.close()
        tel.close()


def test_resume_goals_setting_drives_restored_goals(procs, router_endpoint, session, tmp_path):
    db, port = tmp_path / "goals.sqlite", free_port()
    from soccer.kernel.messages import Goal
    from soccer.web.goals import GoalStore

    store = GoalStore(db)
    store.set(Goal(robot_id=3, x=1.0, y=1.0, theta=0.0))
    store.close()
    web = _start(procs, router_endpoint, db, port, {"SOCCER_RESUME_GOALS": "true"})
    assert bus.wait_alive(session, keys.alive("web", "0"), timeout_s=60), web.output()
    assert httpx.get(f"http://127.0.0.1:{port}/api/robots/3/goal", timeout=10).json()["armed"]
    assert fetch_goals(session, [3])[3].x == 1.0
