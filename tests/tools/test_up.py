"""`soccer-host up`: the process set, readiness order, failure handling, no orphans.

The mechanics are tested with small real child processes (real zenoh sessions,
real liveliness tokens, real signals); the whole system in tests/test_system.py.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from soccer.tools import up as up_mod
from soccer.tools import up_plan
from soccer.tools.up import StartError, Up
from soccer.tools.up_plan import Child, UpOptions
from tests.conftest import REPO, child_pids, free_port, wait_until

# A stand-in service: checks its dependencies' tokens are live when it starts, waits a
# little, declares its own token. Modes: "die" exits 3 before ready; "stubborn"
# ignores SIGTERM; "fork" leaves a grandchild in its process group.
CHILD = textwrap.dedent(
    """
    import time
    print(f"start-at {time.time():.6f}", flush=True)
    import os, signal, subprocess, sys
    from soccer.fabric import bus
    ep, key, mode, deps = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
    if mode == "die":
        print("something is wrong", flush=True)
        sys.exit(3)
    if mode == "stubborn":
        signal.signal(signal.SIGTERM, lambda *a: print("ignoring SIGTERM", flush=True))
    if mode == "fork":
        g = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
        print(f"grandchild {g.pid}", flush=True)
    s = bus.open_session([ep])
    for d in deps:
        ok = bus.wait_alive(s, d, timeout_s=10)
        print(f"dep {d} {'live' if ok else 'MISSING'}", flush=True)
    time.sleep(0.3)
    tok = s.liveliness().declare_token(key)
    print(f"ready-at {time.time():.6f}", flush=True)
    while True:
        time.sleep(0.2)
    """
)


def fake(name: str, ep: str, deps: tuple[str, ...] = (), mode: str = "ok") -> Child:
    key = f"soccer/alive/fake-{name}/0"
    dep_keys = [f"soccer/alive/fake-{d}/0" if d != "router" else up_plan.ROUTER_ALIVE for d in deps]
    cmd = (sys.executable, "-c", CHILD, ep, key, mode, *dep_keys)
    return Child(name, ("fake",), key, deps, command=cmd)


def router_child(ep: str) -> Child:
    return Child("router", ("router", "--listen", ep), up_plan.ROUTER_ALIVE)


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    # zombies still count as "in the group" for kill(); check /proc for live members
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                return True
    return False


def test_plan_is_a_valid_start_order_with_real_option_names() -> None:
    children = up_plan.plan(UpOptions(robots=3, delay_ms=800, port=8123, radio_port=47999))
    names = [c.name for c in children]
    assert names[0] == "router"
    assert set(names) == {"router", "simbot", "radio", "vision", "control", "web"}
    for i, c in enumerate(children):
        assert set(c.depends_on) <= set(names[:i]), f"{c.name} starts before a dependency"
        assert c.alive.startswith("soccer/alive/")
        assert c.argv()[:3] == [sys.executable, "-m", "soccer.tools.cli"]
    by = {c.name: c.args for c in children}
    env = {c.name: c.env for c in children}
    assert env["simbot"]["SOCCER_ROBOTS"] == "3" and env["simbot"]["SOCCER_DELAY_MS"] == "800"
    assert env["simbot"]["SOCCER_RADIO"] == env["radio"]["SOCCER_LINK"] == "udp://127.0.0.1:47999"
    assert env["control"]["SOCCER_ROBOTS"] == "0-2" and env["web"]["SOCCER_PORT"] == "8123"
    assert all(by[n] == (n,) for n in names if n != "router")
    assert all("SOCCER_CONNECT" in c.env for c in children if c.name != "router")
    no_cam = [c.name for c in up_plan.plan(UpOptions(camera=False))]
    assert "vision" not in no_cam
    with pytest.raises(ValueError):
        up_plan.plan(UpOptions(robots=0))


def test_pattern_goes_to_simbot_and_vision_and_a_bad_one_fails_first() -> None:
    env = {c.name: c.env for c in up_plan.plan(UpOptions(pattern="ssl2010"))}
    assert env["simbot"]["SOCCER_PATTERN"] == env["vision"]["SOCCER_PATTERN"] == "ssl2010"
    assert up_plan.plan(UpOptions())[1].env["SOCCER_PATTERN"] == "project"
    with pytest.raises(ValueError, match="unknown pattern"):
        up_plan.plan(UpOptions(pattern="ssl2099"))
    out = subprocess.run(
        [sys.executable, "-m", "soccer.tools.cli", "up", "--dry-run", "--pattern", "ssl2099"],
        capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 2 and "unknown pattern" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_connect_endpoint_for_wildcard_listen() -> None:
    assert up_plan.connect_endpoint("tcp/0.0.0.0:7447") == "tcp/127.0.0.1:7447"
    assert up_plan.connect_endpoint("tcp/10.0.0.2:7000") == "tcp/10.0.0.2:7000"


def test_bad_child_lists_are_refused() -> None:
    with pytest.raises(ValueError):
        Up([Child("a", (), "k"), Child("a", (), "k")])
    with pytest.raises(ValueError):
        Up([Child("a", (), "k", ("nope",))])


def test_dry_run_prints_the_command_lines() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "soccer.tools.cli", "up", "--dry-run", "--robots", "2"],
        capture_output=True, text=True, cwd=REPO, timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert "SOCCER_ROBOTS=2 soccer-host simbot  (after router)" in out.stdout
    assert "SOCCER_ROBOTS=0-1 soccer-host control" in out.stdout


def test_readiness_order_logs_and_clean_shutdown() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    children = [
        router_child(ep),
        fake("a", ep, ("router",)),
        fake("b", ep, ("router", "a")),
        fake("c", ep, ("router", "a", "b"), mode="fork"),
    ]
    out = io.StringIO()
    up = Up(children, connect=ep, out=out, stop_timeout_s=5)
    try:
        up.start()
        assert all(up.is_ready(c.name) for c in children)
        assert up.order == ["router", "a", "b", "c"]
        pids = up.pids()
    finally:
        up.shutdown()
    text = out.getvalue()
    assert "MISSING" not in text
    assert text.count(" live") == 1 + 2 + 3  # every dependency seen live
    stamps = {
        (ln.split("]")[0][1:], ln.split()[-2]): float(ln.split()[-1])
        for ln in text.splitlines() if "start-at" in ln or "ready-at" in ln
    }
    # each child's process started only after every dependency had declared readiness
    for c in children[1:]:
        for d in c.depends_on:
            if d != "router":
                assert stamps[(c.name, "start-at")] > stamps[(d, "ready-at")], (c.name, d)
    assert "[c]      dep soccer/alive/fake-b/0 live" in text
    grandchild = int(text.split("grandchild ")[1].split()[0])
    assert wait_until(lambda: not any(group_alive(p) for p in pids.values()), 10)
    assert not Path(f"/proc/{grandchild}").exists() or "Z" in _state(grandchild)
    # reverse order: c stopped first, router last
    stops = [ln.split("stopped ")[1].split()[0] for ln in text.splitlines() if "stopped " in ln]
    assert stops == ["c", "b", "a", "router"]


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def test_child_dying_during_startup_stops_everything_naming_it() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    children = [router_child(ep), fake("a", ep, ("router",)), fake("bad", ep, ("a",), "die")]
    out = io.StringIO()
    up = Up(children, connect=ep, out=out, stop_timeout_s=5)
    code = up_mod.run(up, duration_s=30)
    assert code == 1
    text = out.getvalue()
    assert "FAILED: bad did not come up: exited with code 3" in text
    assert "something is wrong" in text
    assert not any(group_alive(p) for p in up.pids().values())


def test_stubborn_child_is_killed_after_the_timeout() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    children = [router_child(ep), fake("stubborn", ep, ("router",), "stubborn")]
    out = io.StringIO()
    up = Up(children, connect=ep, out=out, stop_timeout_s=1.0)
    up.start()
    pid = up.pids()["stubborn"]
    up.shutdown()
    assert "stubborn did not stop in 1 s; killing it" in out.getvalue()
    assert not group_alive(pid)


def test_restart_waits_for_the_old_token_to_go() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    children = [router_child(ep), fake("a", ep, ("router",))]
    up = Up(children, connect=ep, out=io.StringIO(), stop_timeout_s=5)
    try:
        up.start()
        old = up.pids()["a"]
        up.stop_child("a", signal.SIGKILL)
        assert wait_until(lambda: not up.is_ready("a", query=True), 10)
        up.restart("a")
        assert up.pids()["a"] != old and up.is_ready("a")
    finally:
        up.shutdown()


def test_start_timeout_names_the_child() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    never = Child("never", (), "soccer/alive/never/0", ("router",),
                  command=(sys.executable, "-c", "import time; time.sleep(60)"))
    up = Up([router_child(ep), never], connect=ep, out=io.StringIO(), start_timeout_s=5)
    with pytest.raises(StartError) as err:
        try:
            up.start()
        finally:
            up.shutdown()
    assert err.value.child == "never" and "not ready" in err.value.reason


def test_run_stops_on_the_stop_event_and_on_a_dead_child() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    stop = threading.Event()
    out = io.StringIO()
    up = Up([router_child(ep), fake("a", ep, ("router",))], connect=ep, out=out)
    t = threading.Thread(target=lambda: up_mod.run(up, stop=stop, banner=["dashboard: X"]))
    t.start()
    assert wait_until(lambda: "dashboard: X" in out.getvalue(), 60)
    os.kill(up.pids()["a"], signal.SIGKILL)
    t.join(30)
    assert not t.is_alive()
    assert "FAILED: a exited with code -9; stopping everything" in out.getvalue()
    assert not any(group_alive(p) for p in up.pids().values())



def test_health_command_reports_a_token(tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    up = Up([router_child(ep), fake("svc", ep, ("router",))], connect=ep, out=io.StringIO())

    def health(service: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "soccer.tools.cli", "health", "--service", service,
             "--timeout", "2"],
            capture_output=True, text=True, timeout=60, cwd=REPO,
            env={**os.environ, "SOCCER_CONNECT": f'["{ep}"]'},
        )

    try:
        up.start()
        ok = health("fake-svc")
        assert ok.returncode == 0 and "alive" in ok.stdout, ok.stdout + ok.stderr
        missing = health("nobody")
        assert missing.returncode == 1 and "NOT alive" in missing.stdout
    finally:
        up.shutdown()


def _up_cli(*args: str, log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "soccer.tools.cli", "up", *args],
        stdout=open(log, "wb"), stderr=subprocess.STDOUT, cwd=REPO,  # noqa: SIM115
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def test_up_cli_refuses_busy_ports_before_starting_anything(tmp_path: Path) -> None:
    import socket

    with socket.socket() as busy:  # the router's port is taken
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        log = tmp_path / "up.log"
        p = _up_cli("--listen", f"tcp/127.0.0.1:{port}", "--port", str(free_port()),
                    "--data-dir", str(tmp_path), log=log)
        assert p.wait(60) == 1
    text = log.read_text()
    assert f"router port 127.0.0.1:{port} is not free" in text, text[-2000:]
    assert "--listen" in text and "started" not in text


def test_busy_ports_names_each_one() -> None:
    import socket

    with socket.socket() as web, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        web.bind(("127.0.0.1", 0))
        web.listen()
        udp.bind(("127.0.0.1", 0))
        opts = UpOptions(listen=f"tcp/127.0.0.1:{free_port()}", port=web.getsockname()[1],
                         radio_port=udp.getsockname()[1])
        problems = up_plan.busy_ports(opts)
    assert len(problems) == 2
    assert "web port" in problems[0] and "--port" in problems[0]
    assert "simbot radio port" in problems[1] and "--radio-port" in problems[1]
    assert up_plan.busy_ports(UpOptions(listen=f"tcp/127.0.0.1:{free_port()}",
                                       port=free_port(), radio_port=free_port())) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_up_cli_stops_cleanly_on_a_signal_during_start_up(tmp_path: Path, sig: int) -> None:
    log = tmp_path / "up.log"
    p = _up_cli("--listen", f"tcp/127.0.0.1:{free_port()}", "--port", str(free_port()),
                "--radio-port", str(free_port()), "--data-dir", str(tmp_path), log=log)
    try:
        assert wait_until(lambda: "simbot ready" in log.read_text() or p.poll() is not None, 90)
        kids = child_pids(p.pid)
        assert kids, log.read_text()[-2000:]
        p.send_signal(sig)
        assert p.wait(60) == 0, log.read_text()[-2000:]
        assert wait_until(lambda: not any(group_alive(k) for k in kids), 10)
        assert "stopped router" in log.read_text()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)


def test_children_do_not_outlive_a_killed_up(tmp_path: Path) -> None:
    """SIGKILL leaves `up` no chance to clean up: its guardian does it."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    script = textwrap.dedent(
        f"""
        import json, sys, threading
        sys.path.insert(0, {str(REPO)!r})
        from tests.tools.test_up import fake, router_child
        from soccer.tools.up import Up
        up = Up([router_child({ep!r}), fake("a", {ep!r}, ("router",), "fork")],
                connect={ep!r}, out=sys.stderr)
        up.start()
        print(json.dumps(up.pids()), flush=True)
        threading.Event().wait()
        """
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert p.stdout is not None
        line = p.stdout.readline()
        assert line, p.stderr.read() if p.stderr else ""
        import json

        pids = list(json.loads(line).values())
        assert all(group_alive(g) for g in pids)
        p.kill()
        p.wait(10)
        assert wait_until(lambda: not any(group_alive(g) for g in pids), 20), [
            g for g in pids if group_alive(g)
        ]
    finally:
        if p.poll() is None:
            p.kill()


SETTINGS = {
    "simbot": ("soccer.simbot.service", "SimbotSettings"),
    "radio": ("soccer.radio.service", "RadioSettings"),
    "vision": ("soccer.vision.service", "VisionSettings"),
    "control": ("soccer.control.service", "ControlSettings"),
    "web": ("soccer.web.service", "WebSettings"),
}


def settings_fields(service: str) -> set[str]:
    import importlib

    mod, cls = SETTINGS[service]
    return set(getattr(importlib.import_module(mod), cls).model_fields)


def test_every_soccer_variable_is_a_real_setting_of_its_service() -> None:
    """The children are configured by env: a renamed setting must fail here, not silently."""
    opts = UpOptions(env={"control": {"SOCCER_GOAL_TOL_M": "0.01"}})
    for c in up_plan.plan(opts):
        if c.name not in SETTINGS:
            continue
        fields = settings_fields(c.name)
        for var in c.env:
            assert var.startswith("SOCCER_")
            assert var[len("SOCCER_"):].lower() in fields, f"{c.name} has no setting for {var}"


def test_children_read_back_exactly_the_settings_up_validated(monkeypatch) -> None:  # noqa: ANN001
    """`up` passes settings as SOCCER_* derived from the settings classes: each child,
    reading only its environment, gets the values plan() was given (floats exactly)."""
    import importlib

    from pydantic import ValidationError

    opts = UpOptions(robots=4, delay_ms=812.5, radio_tick_ms=1000.0 / 60.0,
                     settings={"control": {"goal_tol_m": 0.0125, "align": False}})
    for c in up_plan.plan(opts):
        if c.name not in SETTINGS:
            continue
        for var in [v for v in os.environ if v.startswith("SOCCER_")]:
            monkeypatch.delenv(var)
        for var, value in c.env.items():
            monkeypatch.setenv(var, value)
        mod, cls = SETTINGS[c.name]
        s = getattr(importlib.import_module(mod), cls)()
        assert s.connect == [up_plan.connect_endpoint(opts.listen)]
        if c.name in ("simbot", "control"):
            assert s.delay_ms == 812.5
        if c.name == "radio":
            assert s.tick_ms == 1000.0 / 60.0
        if c.name == "control":
            assert (s.goal_tol_m, s.align, s.robots) == (0.0125, False, "0-3")
    with pytest.raises(ValidationError, match="robot ids"):
        up_plan.plan(UpOptions(settings={"control": {"robots": "0-99"}}))
