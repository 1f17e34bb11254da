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
    goals = fetch_goals(session, [7])
    assert goals[7].x == 1.5 and goals[7].controller == "pfc"
    assert httpx.get(f"{url}/api/robots/7/goal", timeout=10).json()["theta"] == 0.3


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
    n = len(seen)
    time.sleep(1.2)  # over two repeat periods: a released e-stop is not repeated
    assert len(seen) == n
    sub.undeclare()


def test_config_file_is_read(procs, tmp_path):
    cfg = tmp_path / "web.toml"
    cfg.write_text(f'[web]\nhost = "192.0.2.10"\nport = {free_port()}\n')
    p = procs("web", "--config", str(cfg), "--db", str(tmp_path / "g.sqlite"),
              env={"SOCCER_API_TOKEN": ""})
    assert p.p.wait(30) == 2
    assert "refusing to bind '192.0.2.10'" in p.output()
