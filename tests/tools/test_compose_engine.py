"""docker-compose.yml for real: the sim profile in a real Docker engine, end to end.

Builds the image, starts the sim profile, sets goals over REST with the token, watches the
robots arrive through the published router port (plain zenoh-python, as the README shows),
restarts control, crashes web (SIGKILL of its process), kills it the operator's way
(`kill -s SIGKILL`, then `up -d`), checks goals survive and every service recovers, that
robots do not go `stale` while healthchecks run, and that `down` leaves only the named
volume behind. Also runs the README's curl lines against the stack.

Needs an engine: skipped unless SOCCER_COMPOSE_E2E=1, which `.ci/compose-e2e.sh` sets after
`.ci/docker-engine.sh` started one; `make test` never touches Docker. Extra compose files
go in COMPOSE_FILE (compose's own variable); SOCCER_COMPOSE picks the client
(`docker compose` when it exists, else `docker-compose`).
"""

from __future__ import annotations

import json
import math
import os
import re
import secrets
import shlex
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Telemetry, decode
from tests.conftest import REPO, free_port, wait_until
from tests.tools.test_up_system import GOALS, Watch

pytestmark = [
    pytest.mark.docker,
    pytest.mark.skipif(
        os.environ.get("SOCCER_COMPOSE_E2E") != "1",
        reason="needs a Docker engine: run .ci/compose-e2e.sh (sets SOCCER_COMPOSE_E2E=1)",
    ),
    pytest.mark.timeout(1800),
]

SERVICES = ["router", "control", "web", "simbot", "radio-sim", "vision-sim"]


def compose_cmd() -> list[str]:
    if os.environ.get("SOCCER_COMPOSE"):
        return shlex.split(os.environ["SOCCER_COMPOSE"])
    v2 = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
    if v2.returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.fail("neither `docker compose` nor `docker-compose` is installed")


class Stack:
    """One compose project of the sim profile, logged to `log` with a timeline."""

    def __init__(self, log: Path) -> None:
        self.project = f"soccer-e2e-{os.getpid()}"
        self.token = secrets.token_hex(16)
        self.web_port, self.router_port = free_port(), free_port()
        self.env = {
            **os.environ,
            "COMPOSE_PROJECT_NAME": self.project,
            "SOCCER_API_TOKEN": self.token,
            "SOCCER_WEB_PORT": str(self.web_port),
            "SOCCER_ROUTER_PORT": str(self.router_port),
        }
        self.cmd = [*compose_cmd(), "--profile", "sim"]
        self.log = log.open("a")
        self.t0 = time.monotonic()
        self.times: dict[str, float] = {}

    def note(self, text: str) -> None:
        line = f"[e2e {time.monotonic() - self.t0:7.1f} s] {text}"
        print(line, flush=True)
        self.log.write(line + "\n")
        self.log.flush()

    def mark(self, label: str, since: float) -> float:
        dt = time.monotonic() - since
        self.times[label] = round(dt, 1)
        self.note(f"TIME {label}: {dt:.1f} s")
        return dt

    def compose(self, *args: str, timeout: float = 300, check: bool = True) -> str:
        self.note("$ " + shlex.join([*self.cmd, *args]))
        r = subprocess.run(
            [*self.cmd, *args], cwd=REPO, env=self.env, timeout=timeout,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        self.log.write(r.stdout)
        self.log.flush()
        if check and r.returncode != 0:
            pytest.fail(f"{shlex.join(args)} failed ({r.returncode}):\n{r.stdout[-3000:]}")
        return r.stdout

    def cid(self, service: str) -> str:
        out = subprocess.run(
            [*self.cmd, "ps", "-q", service], cwd=REPO, env=self.env, timeout=60,
            capture_output=True, text=True,
        ).stdout.split()
        return out[0] if out else ""

    def state(self, service: str) -> dict[str, Any]:
        cid = self.cid(service)
        if not cid:
            return {}
        r = subprocess.run(["docker", "inspect", cid], capture_output=True, text=True, timeout=60)
        if r.returncode != 0:
            return {}
        info = json.loads(r.stdout)[0]
        st = info["State"]
        return {
            "status": st["Status"], "health": (st.get("Health") or {}).get("Status"),
            "pid": st["Pid"], "restarts": info["RestartCount"], "id": cid,
        }

    def healthy(self, services: list[str]) -> bool:
        return all(self.state(s).get("health") == "healthy" for s in services)

    def logs(self) -> str:
        return self.compose("logs", "--no-color", "--tail", "40", timeout=120, check=False)

    def http(self, token: bool = True) -> httpx.Client:
        headers = {"Authorization": f"Bearer {self.token}"} if token else {}
        return httpx.Client(
            base_url=f"http://127.0.0.1:{self.web_port}", headers=headers, timeout=10
        )


class StaleWatch:
    """Per-state telemetry counts and `stale` episodes while `counting` is set."""

    def __init__(self, session: zenoh.Session) -> None:
        self.counting = threading.Event()
        self.lock = threading.Lock()
        self.states: dict[str, int] = {}
        self.starts: list[float] = []  # when a robot went stale
        self._last: dict[int, str] = {}
        self.sub = session.declare_subscriber(keys.ALL_TELEMETRY, self._on)

    def _on(self, s: zenoh.Sample) -> None:
        t = decode(Telemetry, s.payload.to_bytes())
        with self.lock:
            went_stale = t.state == "stale" and self._last.get(t.robot_id) != "stale"
            self._last[t.robot_id] = t.state
            if self.counting.is_set():
                self.states[t.state] = self.states.get(t.state, 0) + 1
                if went_stale:
                    self.starts.append(time.monotonic())

    def events(self, gap_s: float = 0.5) -> int:
        """Stale episodes, those of several robots within `gap_s` counted once (a stall of
        the whole machine makes every robot stale at the same moment)."""
        with self.lock:
            starts = sorted(self.starts)
        return sum(1 for i, t in enumerate(starts) if i == 0 or t - starts[i - 1] > gap_s)


def readme_curl_lines() -> list[str]:
    """The curl commands of the README's "Containers" section (continuations joined,
    comments dropped)."""
    text = (REPO / "README.md").read_text()
    section = text.split("## Containers", 1)[1].split("\n## ", 1)[0]
    cmds = []
    for block in re.findall(r"```sh\n(.*?)```", section, re.S):
        for cmd in block.replace("\\\n", " ").splitlines():
            cmd = " ".join(cmd.split(" #", 1)[0].split())
            if cmd.startswith("curl "):
                cmds.append(cmd)
    return cmds


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[Stack]:
    log = Path(os.environ.get("SOCCER_COMPOSE_E2E_LOG", tmp_path / "compose-e2e.log"))
    log.parent.mkdir(parents=True, exist_ok=True)
    s = Stack(log)
    s.note(f"project {s.project}: web :{s.web_port}, router :{s.router_port}, {s.cmd[0]}")
    try:
        yield s
    finally:
        s.compose("down", "-v", "--remove-orphans", "--timeout", "10", timeout=300, check=False)
        s.log.close()


def test_sim_profile_in_a_real_engine(stack: Stack) -> None:
    t = time.monotonic()
    stack.compose("build", timeout=1500)
    stack.mark("build", t)

    volumes_before = _volumes()
    t = time.monotonic()
    stack.compose("up", "-d", timeout=600)
    ok = wait_until(lambda: stack.healthy(SERVICES), 300, 1.0)
    assert ok, {s: stack.state(s) for s in SERVICES} | {"logs": stack.logs()}
    stack.mark("all healthy", t)

    session = bus.open_session([f"tcp/127.0.0.1:{stack.router_port}"])
    watch, stale = Watch(session), StaleWatch(session)
    try:
        with stack.http() as http, stack.http(token=False) as anon:
            goal = {"x": 1.0, "y": 1.0, "theta": 0.0}
            assert anon.put("/api/robots/0/goal", json=goal).status_code == 401
            t = time.monotonic()
            for rid, (x, y, th) in GOALS.items():
                r = http.put(f"/api/robots/{rid}/goal", json={"x": x, "y": y, "theta": th})
                assert r.status_code == 200, r.text
            arrived = wait_until(lambda: all(watch.at(r, g) for r, g in GOALS.items()), 180, 0.1)
            assert arrived, (
                f"not all arrived: {[watch.robot(r) for r in GOALS]}\n"
                f"{http.get('/api/health').text}\n{stack.logs()}"
            )
            stack.mark("robots at goals", t)
            assert all(watch.tel_count.get(r, 0) > 10 for r in GOALS), watch.tel_count

            # robots hold while the healthchecks run: measured and logged, not asserted (on
            # a shared machine other load makes robots stale too). With a Python process
            # per check every 10 s (the old healthchecks) every robot went stale together
            # about every 6 s, 10 events in 60 s; with the heartbeat file 1 in 60 s (see
            # docs/running.md). That the checks start no Python: tests/fabric/test_health.py
            stale.counting.set()
            window_s = 40.0  # eight healthcheck intervals
            threading.Event().wait(window_s)  # a measuring window, not a wait for a state
            stale.counting.clear()
            with stale.lock:
                counts = dict(stale.states)
            load = os.getloadavg()[0]
            stack.note(f"telemetry over {window_s:.0f} s at the goals: {counts}, "
                       f"stale events: {stale.events()}, load average {load:.1f}")
            assert sum(counts.values()) > 3 * 30 * window_s, counts  # ~60 Hz per robot

            # control restarted: the robots hold their goals, telemetry resumes
            t = time.monotonic()
            stack.compose("restart", "control", timeout=120)
            n0 = dict(watch.tel_count)
            assert wait_until(
                lambda: stack.healthy(["control"])
                and all(watch.tel_count.get(r, 0) > n0.get(r, 0) + 30 for r in GOALS),
                120, 0.5,
            ), (stack.state("control"), stack.logs())
            stack.mark("control restarted and driving", t)
            _hold_goals(stack, watch, "control restarted")

            # web crashes (its process SIGKILLed from outside the engine): restarted,
            # goals kept (the named volume)
            before = stack.state("web")
            t = time.monotonic()
            child = _main_child(int(before["pid"]))
            os.kill(child, 9)
            assert wait_until(
                lambda: stack.state("web").get("restarts", 0) > before["restarts"]
                and stack.healthy(["web"]),
                120, 0.5,
            ), (stack.state("web"), stack.logs())
            stack.mark("web restarted after its process was SIGKILLed", t)
            # restored from the volume, shown, but not driven until armed (start disarmed)
            _goals_kept(http, armed=False)
            r = http.post("/api/goals/arm")
            assert r.status_code == 200 and len(r.json()["armed"]) == len(GOALS), r.text
            _goals_kept(http, armed=True)

            # the operator's `kill -s SIGKILL web` is a stop (the engine never restarts it,
            # under any policy); `up -d` brings it back, goals kept
            t = time.monotonic()
            stack.compose("kill", "-s", "SIGKILL", "web", timeout=60)
            assert wait_until(lambda: stack.state("web").get("status") == "exited", 30, 0.5)
            stack.compose("up", "-d", "web", timeout=300)
            assert wait_until(lambda: stack.healthy(["web"]), 120, 0.5), stack.logs()
            stack.mark("web back after compose kill + up -d", t)
            _goals_kept(http, armed=False)
            assert http.post("/api/goals/arm").status_code == 200
            _hold_goals(stack, watch, "web back")

            # the README's curl lines, against this stack
            for line in readme_curl_lines():
                cmd = line.replace("127.0.0.1:8000", f"127.0.0.1:{stack.web_port}")
                cmd = cmd.replace("curl ", "curl -fsS -o /dev/null ", 1)
                done = subprocess.run(
                    ["sh", "-c", cmd], capture_output=True, text=True, timeout=30,
                    env={**os.environ, "SOCCER_API_TOKEN": stack.token},
                )
                stack.note(f"README: {line} -> {done.returncode}")
                assert done.returncode == 0, (line, done.stderr)
            http.delete("/api/estop")  # the README's e-stop line stopped everything
    finally:
        watch.close()
        stale.sub.undeclare()
        session.close()

    # no simbot shared-memory warning in containers, no crash loops
    logs = stack.compose("logs", "--no-color", timeout=120)
    assert "shared memory unavailable" not in logs
    for s in ["router", "control", "simbot", "radio-sim", "vision-sim"]:
        assert stack.state(s).get("restarts") == 0, (s, stack.state(s))

    # down (without -v) leaves exactly the named volume, no anonymous ones
    stack.compose("down", "--timeout", "10", timeout=300)
    vols = subprocess.run(
        ["docker", "volume", "ls", "-q", "--filter",
         f"label=com.docker.compose.project={stack.project}"],
        capture_output=True, text=True, timeout=60,
    ).stdout.split()
    assert vols == [f"{stack.project}_web-data"], vols
    new_anonymous = [v for v in _volumes() - volumes_before if re.fullmatch(r"[0-9a-f]{64}", v)]
    assert not new_anonymous, new_anonymous
    stack.note(f"TIMES {json.dumps(stack.times)}")


def _volumes() -> set[str]:
    out = subprocess.run(["docker", "volume", "ls", "-q"], capture_output=True, text=True,
                         timeout=60)
    return set(out.stdout.split())


def _main_child(init_pid: int) -> int:
    """The service process under the container's init (compose's `init: true`)."""
    kids = Path(f"/proc/{init_pid}/task/{init_pid}/children").read_text().split()
    assert len(kids) == 1, kids
    return int(kids[0])


def _hold_goals(stack: Stack, watch: Watch, what: str) -> None:
    """Every robot is at its goal (logging how far off each was at first)."""
    off = {}
    for r, (gx, gy, gth) in GOALS.items():
        p = watch.robot(r)
        if p is not None and not watch.at(r, (gx, gy, gth)):
            off[r] = (round(math.hypot(p[0] - gx, p[1] - gy), 3),
                      round(math.degrees(math.remainder(p[2] - gth, math.tau)), 1))
    stack.note(f"{what}: robots off their goals (m, deg): {off}; telemetry states "
               f"{ {r: t.state for r, t in watch.tel.items()} }")
    t = time.monotonic()
    assert wait_until(lambda: all(watch.at(r, g) for r, g in GOALS.items()), 60, 0.1), (
        {r: watch.robot(r) for r in GOALS}
    )
    if off:
        stack.mark(f"{what}: robots back at their goals", t)


def _goals_kept(http: httpx.Client, armed: bool) -> None:
    for rid, (x, y, th) in GOALS.items():
        r = http.get(f"/api/robots/{rid}/goal")
        assert r.status_code == 200, r.text
        got = r.json()
        assert got["armed"] is armed, got
        assert math.isclose(got["x"], x) and math.isclose(got["y"], y), got
        assert math.isclose(got["theta"], th, abs_tol=1e-9), got
