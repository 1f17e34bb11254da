"""The whole system through `up`'s process set: goals over REST, robots arrive, faults.

Real processes (router, simbot with its virtual camera, vision, control, radio over
UDP, web), real Zenoh, real HTTP. Bounded waits everywhere; outcomes, not timings.
"""

from __future__ import annotations

import io
import math
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import zenoh

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, Telemetry, Truth, decode
from soccer.tools import record, up_plan
from soccer.tools import up as up_mod
from tests.conftest import REPO, child_pids, free_port, wait_until

pytestmark = pytest.mark.slow


LIGHT: dict[str, list[str]] = {}  # the default 1280x1024 camera: markers need >= 250 px/m
POS_TOL_M, HEAD_TOL_RAD = 0.05, math.radians(10)


class Watch:
    """A plain zenoh-python observer: latest truth, telemetry and commands per robot."""

    def __init__(self, session: zenoh.Session) -> None:
        self.lock = threading.Lock()
        self.truth: Truth | None = None
        self.tel: dict[int, Telemetry] = {}
        self.tel_count: dict[int, int] = {}
        self.cmd: dict[int, Cmd] = {}
        self.subs = [
            session.declare_subscriber(keys.TRUTH, self._truth),
            session.declare_subscriber(keys.ALL_TELEMETRY, self._tel),
            session.declare_subscriber(keys.ALL_CMDS, self._cmd),
        ]

    def _truth(self, s: zenoh.Sample) -> None:
        with self.lock:
            self.truth = decode(Truth, s.payload.to_bytes())

    def _tel(self, s: zenoh.Sample) -> None:
        t = decode(Telemetry, s.payload.to_bytes())
        with self.lock:
            self.tel[t.robot_id] = t
            self.tel_count[t.robot_id] = self.tel_count.get(t.robot_id, 0) + 1

    def _cmd(self, s: zenoh.Sample) -> None:
        c = decode(Cmd, s.payload.to_bytes())
        with self.lock:
            self.cmd[c.robot_id] = c

    def robot(self, rid: int) -> tuple[float, float, float, float, float] | None:
        with self.lock:
            if self.truth is None:
                return None
            for r in self.truth.robots:
                if r.robot_id == rid:
                    return r.x, r.y, r.theta, r.v, r.omega
        return None

    def at(self, rid: int, goal: tuple[float, float, float]) -> bool:
        r = self.robot(rid)
        if r is None:
            return False
        dth = math.remainder(r[2] - goal[2], math.tau)
        return math.hypot(r[0] - goal[0], r[1] - goal[1]) <= POS_TOL_M and abs(dth) <= HEAD_TOL_RAD

    def moving(self, rid: int) -> bool:
        r = self.robot(rid)
        return r is not None and abs(r[3]) > 0.05

    def at_rest(self, rid: int) -> bool:
        r = self.robot(rid)
        return r is not None and abs(r[3]) < 1e-3 and abs(r[4]) < 1e-2

    def close(self) -> None:
        bus.close_quietly(self.subs)


def put_goal(http: httpx.Client, rid: int, goal: tuple[float, float, float]) -> None:
    r = http.put(f"/api/robots/{rid}/goal", json={"x": goal[0], "y": goal[1], "theta": goal[2]})
    assert r.status_code == 200, r.text


GOALS = {0: (0.4, 0.9, math.pi / 2), 1: (1.2, 0.4, 0.0), 2: (0.6, -0.1, math.pi)}


def _pgids_alive(pids: list[int]) -> list[int]:
    alive = []
    for pid in pids:
        try:
            os.killpg(pid, 0)
        except ProcessLookupError:
            continue
        state = Path(f"/proc/{pid}/stat")
        if state.exists() and state.read_text().rsplit(")", 1)[1].split()[0] != "Z":
            alive.append(pid)
    return alive


def test_up_three_robots_reach_rest_goals_and_record(tmp_path: Path) -> None:
    """Must show 1 (and 4): `soccer-host up --robots 3`, goals over REST, arrival."""
    port, zport, rport = free_port(), free_port(), free_port()
    ep = f"tcp/127.0.0.1:{zport}"
    log = open(tmp_path / "up.log", "wb")  # noqa: SIM115
    args = [
        sys.executable, "-m", "soccer.tools.cli", "up", "--robots", "3", "--port", str(port),
        "--listen", ep, "--radio-port", str(rport), "--data-dir", str(tmp_path / "data"),
        "--duration", "240", "--record", str(tmp_path / "run.mcap"),
    ]
    proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    text = lambda: (tmp_path / "up.log").read_text(errors="replace")  # noqa: E731
    session = None
    watch = None
    try:
        assert wait_until(lambda: "dashboard: http" in text() or proc.poll() is not None, 150, 0.2)
        assert proc.poll() is None, text()[-4000:]
        assert f"dashboard: http://127.0.0.1:{port}/" in text()
        session = bus.open_session([ep])
        watch = Watch(session)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            for rid, goal in GOALS.items():
                put_goal(http, rid, goal)
            arrived = wait_until(lambda: all(watch.at(r, g) for r, g in GOALS.items()), 60, 0.05)
            assert arrived, f"not all arrived: {[watch.robot(r) for r in GOALS]}\n{text()[-3000:]}"
            assert set(watch.tel) >= {0, 1, 2}
            assert all(watch.tel_count[r] > 10 for r in GOALS)
        # clean stop: SIGTERM to `up`, every child gone, exit code 0
        kids = child_pids(proc.pid)
        assert len(kids) == 8, kids  # six services, the recorder and the guardian
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) == 0, text()[-3000:]
        assert wait_until(lambda: not _pgids_alive(kids), 10), _pgids_alive(kids)
        # the recording `up --record` made of the whole run
        check_recording(tmp_path / "run.mcap", text())
    finally:
        if watch:
            watch.close()
        if session is not None:
            session.close()
        if proc.poll() is None:  # a failed assertion: still stop it cleanly
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()  # its guardian then stops the children
                proc.wait(10)
        log.close()


def check_recording(path: Path, printed: str) -> None:
    """Must show 4: pose, cmd and telemetry channels with consistent, complete counts."""
    counts = record.summary_counts(path)
    for rid in GOALS:
        for topic in ("pose", "cmd", "telemetry"):
            assert counts.get(keys.robot(rid, topic), 0) > 20, (topic, counts)
    # the CLI printed the same counts it wrote
    for topic, n in counts.items():
        assert f"{n:8d}  {topic}" in printed
    msgs = list(record.read_messages(path))
    for rid in GOALS:
        cmd_msgs = [m for m in msgs if m.topic == keys.cmd(rid)]
        seqs = [decode(Cmd, m.data).seq for m in cmd_msgs]
        # in order, none twice, and (almost) none missing: Zenoh may drop a command
        # under congestion by design (the next one supersedes it), never reorder it
        assert seqs == sorted(set(seqs)), "cmd duplicated or reordered in the recording"
        span = seqs[-1] - seqs[0] + 1
        assert len(seqs) >= 0.98 * span, (len(seqs), span)
        # one command per control period (60 Hz) over the recorded time
        dt = (cmd_msgs[-1].publish_time_ns - cmd_msgs[0].publish_time_ns) / 1e9
        assert abs(len(seqs) - 60 * dt) <= 0.1 * 60 * dt + 2, (len(seqs), dt)
        tel = counts[keys.telemetry(rid)]
        assert abs(tel - len(seqs)) <= 0.02 * span + 3, (tel, len(seqs))  # one per command
    schemas = {m.topic: m.schema for m in msgs}
    assert schemas[keys.pose(0)] == "Pose" and schemas[keys.cmd(0)] == "Cmd"
    assert schemas[keys.telemetry(0)] == "Telemetry" and schemas[keys.TRUTH] == "Truth"


@pytest.fixture
def system(tmp_path: Path) -> Iterator[tuple[up_mod.Up, int, str]]:
    port, zport, rport = free_port(), free_port(), free_port()
    opts = up_plan.UpOptions(
        robots=3, port=port, listen=f"tcp/127.0.0.1:{zport}", radio_port=rport,
        data_dir=str(tmp_path / "data"), extra=LIGHT,
    )
    out = io.StringIO()
    up = up_mod.Up(up_plan.plan(opts), connect=f"tcp/127.0.0.1:{zport}", out=out,
                   log_dir=tmp_path / "logs")
    try:
        up.start()
        yield up, port, f"tcp/127.0.0.1:{zport}"
    finally:
        up.shutdown()


def test_faults_control_radio_vision_web(system: tuple[up_mod.Up, int, str]) -> None:
    """Must show 3: kill/restart control, kill radio, stop vision, restart web."""
    up, port, ep = system
    session = bus.open_session([ep])
    watch = Watch(session)
    http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10)
    far = (1.8, 1.6, 0.0)
    try:
        # 1. control killed mid-run, started again: the robot resumes its goal
        put_goal(http, 0, far)
        assert wait_until(lambda: watch.moving(0), 30), watch.robot(0)
        up.stop_child("control", signal.SIGKILL)
        assert wait_until(lambda: watch.at_rest(0), 10), "robot kept going without control"
        stopped_at = watch.robot(0)
        up.restart("control")
        assert wait_until(lambda: watch.at(0, far), 60), (stopped_at, watch.robot(0))
        assert watch.tel[0].state in ("holding", "tracking")

        # 2. web restarted: the goals are still there, restored disarmed (docs/web.md,
        # issue 13 item 2), and served on Zenoh again once an operator arms them
        up.restart("web")
        r = http.get("/api/robots/0/goal")
        assert r.status_code == 200 and abs(r.json()["x"] - far[0]) < 1e-9, r.text
        assert r.json()["armed"] is False
        from soccer.fabric.bus import fetch_goals

        assert fetch_goals(session, [0], timeout_s=1.0) == {}
        assert http.post("/api/goals/arm").status_code == 200
        assert fetch_goals(session, [0])[0].x == pytest.approx(far[0])

        # 3. radio killed while robots move: simbot's watchdog stops every robot
        put_goal(http, 1, (-0.5, 2.0, 0.0))
        put_goal(http, 2, (2.5, 2.0, 0.0))
        assert wait_until(lambda: watch.moving(1) and watch.moving(2), 30)
        up.stop_child("radio", signal.SIGKILL)
        assert wait_until(lambda: all(watch.at_rest(r) for r in (0, 1, 2)), 5), [
            watch.robot(r) for r in (0, 1, 2)
        ]
        up.restart("radio")

        # 4. vision stopped: control goes stale and commands zero for every robot
        up.stop_child("vision")

        def stale() -> bool:
            with watch.lock:
                tel = dict(watch.tel)
                cmd = dict(watch.cmd)
            return all(
                r in tel and tel[r].state == "stale" and r in cmd
                and cmd[r].omega_left == 0.0 and cmd[r].omega_right == 0.0
                for r in (0, 1, 2)
            )

        assert wait_until(stale, 10), (watch.tel, watch.cmd)
        # still stale and zero some periods later (not a one-off)
        with watch.lock:
            seen = dict(watch.tel_count)
        assert wait_until(
            lambda: all(watch.tel_count[r] >= seen[r] + 10 for r in (0, 1, 2)), 10
        )
        assert stale()
    finally:
        http.close()
        watch.close()
        session.close()
