"""Several hosts without zenohd: `soccer-host router --connect` meshes routers.

First two in-process routers (publications, queries and liveliness cross; a router may
start before its neighbour), then the whole system as real processes over two routers
with control sharded across them. Multicast scouting is off everywhere, so the two
halves can only meet through the routers' `--connect`.
"""

from __future__ import annotations

import io
import math
import threading
from pathlib import Path

import httpx
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.router import BackgroundRouter
from soccer.kernel.messages import Goal, Truth, decode
from soccer.tools import up as up_mod
from soccer.tools import up_plan
from soccer.tools.up_plan import Child
from tests.conftest import free_port, wait_until


def test_two_meshed_routers_carry_puts_queries_and_liveliness() -> None:
    a_ep = f"tcp/127.0.0.1:{free_port()}"
    # b starts first and keeps retrying a, as a host booting before its neighbour would
    b = BackgroundRouter(connect=[a_ep], instance="b")
    a = BackgroundRouter(listen=a_ep, instance="a")
    on_a, on_b = bus.open_session([a.endpoint]), bus.open_session([b.endpoint])
    got: list[Goal] = []
    done = threading.Event()

    def on_goal(sample: object) -> None:
        got.append(decode(Goal, sample.payload.to_bytes()))  # type: ignore[attr-defined]
        done.set()

    decls: list[object] = []
    try:
        assert bus.wait_alive(on_b, keys.alive("router", "a"), timeout_s=15)
        assert bus.wait_alive(on_a, keys.alive("router", "b"), timeout_s=15)
        decls.append(on_b.declare_subscriber(keys.goal(2), on_goal))
        decls.append(on_a.declare_queryable(
            "soccer/test/echo", lambda q: q.reply(q.key_expr, b"from a")
        ))
        token = on_a.liveliness().declare_token(keys.alive("test", "a"))
        decls.append(token)
        assert bus.wait_alive(on_b, keys.alive("test", "a"), timeout_s=10)
        goal = Goal(robot_id=2, x=1.0, y=0.5, theta=0.0)
        # the subscription crosses the mesh asynchronously: publish until it arrives
        def delivered() -> bool:
            bus.put(on_a, keys.goal(2), goal)
            return done.is_set()

        assert wait_until(delivered, 10, 0.1)
        assert got[0].x == 1.0 and got[0].robot_id == 2
        replies = list(on_b.get("soccer/test/echo", timeout=5.0))
        assert [r.ok.payload.to_bytes() for r in replies if r.ok] == [b"from a"]
    finally:
        bus.close_quietly(decls)
        on_a.close()
        on_b.close()
        a.stop()
        b.stop()


GOALS = {0: (0.4, 0.9, math.pi / 2), 1: (1.2, 0.4, 0.0), 2: (0.6, -0.1, math.pi)}
POS_TOL_M, HEAD_TOL_RAD = 0.05, math.radians(10)


@pytest.mark.slow
def test_control_sharded_over_two_meshed_routers_every_robot_arrives(tmp_path: Path) -> None:
    """Host A: router a, simbot, vision, control robots 0-1. Host B: router b (--connect a),
    radio, web, control robot 2. Goals over REST on B; every robot reaches its goal."""
    a_port, b_port, web_port, udp_port = free_port(), free_port(), free_port(), free_port()
    a_ep, b_ep = f"tcp/127.0.0.1:{a_port}", f"tcp/127.0.0.1:{b_port}"
    opts = up_plan.UpOptions(
        robots=3, port=web_port, listen=a_ep, radio_port=udp_port,
        data_dir=str(tmp_path / "data"),
    )
    base = {c.name: c for c in up_plan.plan(opts)}

    def moved(name: str, ep: str, deps: tuple[str, ...], service: str | None = None,
              instance: str = "0", **env: str) -> Child:
        """`up`'s child `service`, connected to router `ep` instead."""
        c = base[service or name]
        return Child(name, c.args, keys.alive(c.args[0], instance), deps,
                     {**c.env, "SOCCER_CONNECT": f'["{ep}"]', **env})

    children = [
        Child("router", ("router", "--listen", a_ep, "--instance", "a"), "soccer/alive/router/a"),
        Child("router-b", ("router", "--listen", b_ep, "--connect", a_ep, "--instance", "b"),
              "soccer/alive/router/b", ("router",)),
        moved("simbot", a_ep, ("router",)),
        moved("vision", a_ep, ("simbot",)),
        moved("radio", b_ep, ("router-b", "simbot")),
        moved("control-a", a_ep, ("vision",), "control", "a",
              SOCCER_ROBOTS="0-1", SOCCER_INSTANCE="a"),
        moved("control-b", b_ep, ("router-b", "vision"), "control", "b",
              SOCCER_ROBOTS="2", SOCCER_INSTANCE="b"),
        moved("web", b_ep, ("router-b",)),
    ]
    up = up_mod.Up(children, connect=a_ep, out=io.StringIO(), log_dir=tmp_path / "logs",
                   start_timeout_s=120)
    truth: list[Truth] = []
    session = sub = None
    try:
        up.start()
        session = bus.open_session([b_ep])  # the observer sits on B; truth comes from A
        sub = session.declare_subscriber(
            keys.TRUTH, lambda s: truth.append(decode(Truth, s.payload.to_bytes()))
        )

        def at(rid: int) -> bool:
            if not truth:
                return False
            gx, gy, gth = GOALS[rid]
            for r in truth[-1].robots:
                if r.robot_id == rid:
                    dth = math.remainder(r.theta - gth, math.tau)
                    return math.hypot(r.x - gx, r.y - gy) <= POS_TOL_M and abs(dth) <= HEAD_TOL_RAD
            return False

        with httpx.Client(base_url=f"http://127.0.0.1:{web_port}", timeout=10) as http:
            for rid, (x, y, th) in GOALS.items():
                r = http.put(f"/api/robots/{rid}/goal", json={"x": x, "y": y, "theta": th})
                assert r.status_code == 200, r.text
            arrived = wait_until(lambda: all(at(r) for r in GOALS), 90, 0.1)
            last = truth[-1].robots if truth else []
            assert arrived, f"not all arrived: {last}\n{_logs(tmp_path)}"
    finally:
        if sub is not None:
            sub.undeclare()
        if session is not None:
            session.close()
        up.shutdown()


def _logs(tmp_path: Path) -> str:
    out = []
    for f in sorted((tmp_path / "logs").glob("*")):
        out.append(f"--- {f.name}\n{f.read_text(errors='replace')[-1500:]}")
    return "\n".join(out)
