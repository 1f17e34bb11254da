"""The heartbeat file behind the cheap container healthchecks (soccer/fabric/health.py).

Real router, real sessions; the compose healthcheck's own shell command judges the file.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import yaml

from soccer.fabric import bus
from soccer.fabric.health import Heartbeat, connected, declare_alive
from soccer.fabric.router import BackgroundRouter
from tests.conftest import REPO, wait_until

PERIOD_S = 0.05


def compose_check(health_file: Path) -> int:
    """Exit code of docker-compose.yml's healthcheck command for this file."""
    doc = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    test = doc["x-health"]["test"]
    assert test[0] == "CMD-SHELL"
    cmd = test[1].replace("$$", "$")  # compose's escape for a literal $
    env = {"PATH": os.environ["PATH"], "SOCCER_HEALTH_FILE": str(health_file)}
    return subprocess.run(["sh", "-c", cmd], env=env, timeout=10).returncode


def test_compose_check_is_a_shell_age_test_of_the_file(tmp_path: Path) -> None:
    f = tmp_path / "beat"
    assert compose_check(f) != 0  # no file: unhealthy
    f.touch()
    assert compose_check(f) == 0
    old = time.time() - 11
    os.utime(f, (old, old))
    assert compose_check(f) != 0  # not touched for 11 s: unhealthy
    doc = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    for name, svc in doc["services"].items():
        assert "python" not in " ".join(svc["healthcheck"]["test"]), name


def test_heartbeat_follows_the_router_connection(tmp_path: Path) -> None:
    f = tmp_path / "beat"
    f.write_text("from a previous run")  # a restarted service is not healthy on old beats
    router = BackgroundRouter()
    session = bus.open_session([router.endpoint])
    hb = None
    try:
        assert wait_until(lambda: connected(session), 10)
        hb = Heartbeat(f, session, period_s=PERIOD_S)
        assert not f.exists() or f.read_text() == ""
        assert wait_until(lambda: hb.beats >= 3 and f.exists(), 5)
        assert compose_check(f) == 0
        router.stop()
        assert wait_until(lambda: not connected(session), 10)
        beats = hb.beats
        # six periods without a router: no beat (the file ages, the check will fail)
        assert not wait_until(lambda: hb.beats > beats + 1, 6 * PERIOD_S)
        router = BackgroundRouter(listen=router.endpoint)  # the router is back
        assert wait_until(lambda: hb.beats > beats + 2, 15)
    finally:
        if hb is not None:
            hb.stop()
        session.close()
        router.stop()
    assert not f.exists()  # stopped: removed


def test_declare_alive_token_and_heartbeat_end_together(tmp_path: Path) -> None:
    f = tmp_path / "beat"
    router = BackgroundRouter()
    session = bus.open_session([router.endpoint])
    watcher = bus.open_session([router.endpoint])
    try:
        alive = declare_alive(session, "soccer/alive/test/0", f, period_s=PERIOD_S)
        assert bus.wait_alive(watcher, "soccer/alive/test/0", timeout_s=10)
        assert wait_until(f.exists, 5)
        alive.undeclare()
        assert not f.exists()
        assert wait_until(lambda: not bus.alive_tokens(watcher, "soccer/alive/test/0", 0.3), 10)
        # without a file: only the token
        plain = declare_alive(session, "soccer/alive/test/1")
        assert plain.heartbeat is None
        plain.undeclare()
    finally:
        watcher.close()
        session.close()
        router.stop()


def test_a_router_beats_while_it_runs(tmp_path: Path) -> None:
    """A router's heartbeat needs no neighbour: it is the one the others connect to."""
    import zenoh

    from soccer.fabric.router import router_config

    f = tmp_path / "router-beat"
    with zenoh.open(router_config([f"tcp/127.0.0.1:{bus.free_port()}"])) as session:
        assert not connected(session)  # as a client it would have no router...
        assert connected(session, router=True)  # ...as the router it is up while open
        hb = Heartbeat(f, session, period_s=PERIOD_S, router=True)
        assert wait_until(lambda: hb.beats >= 2, 5)
        hb.stop()
    assert not connected(session, router=True)  # closed


def test_every_service_skeleton_beats_once_announced(tmp_path: Path) -> None:
    """fabric/runner.serve (every service's main) starts the heartbeat with the token."""
    import threading

    from soccer.fabric.runner import Run, serve

    f = tmp_path / "svc-beat"
    router = BackgroundRouter()
    seen: dict[str, bool] = {}

    def body(run: Run) -> None:
        assert wait_until(lambda: connected(run.session), 10)
        seen["before_announce"] = f.exists()
        run.announce()
        seen["after_announce"] = wait_until(f.exists, 5)

    try:
        serve([router.endpoint], "test", "0", body, stop=threading.Event(), health_file=f,
              signals=())
    finally:
        router.stop()
    assert seen == {"before_announce": False, "after_announce": True}
    assert not f.exists()  # the run ended: removed with the token
