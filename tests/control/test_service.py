"""The control service end to end: real router, real `soccer-host control` processes,
the pure plant + delay line as the robots and camera (tests/control/harness.py)."""

from __future__ import annotations

import math
import re
import threading
import time

import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Estop, Goal, Telemetry, decode
from soccer.web.goals import GoalServer, GoalStore
from tests.conftest import wait_until
from tests.control.harness import PlantHarness

PERIOD = 1 / 60
GOAL = (2.0, 2.0, math.pi / 2)  # the paper's scenario: (0, 0, 0 deg) -> (2, 2, 90 deg)


class Telemetries:
    def __init__(self, session) -> None:
        self.by_robot: dict[int, list[Telemetry]] = {}
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(keys.ALL_TELEMETRY, self._on)

    def _on(self, sample) -> None:
        m = decode(Telemetry, sample.payload.to_bytes())
        with self._lock:
            self.by_robot.setdefault(m.robot_id, []).append(m)

    def of(self, rid: int) -> list[Telemetry]:
        with self._lock:
            return list(self.by_robot.get(rid, []))

    def tracking_errors(self, rid: int) -> list[float]:
        """The tracking error (m) of every telemetry while the robot was tracking."""
        return [m.tracking_error for m in self.of(rid)
                if m.state == "tracking" and m.tracking_error is not None]

    def state(self, rid: int) -> str | None:
        ms = self.of(rid)
        return ms[-1].state if ms else None

    def close(self) -> None:
        self._sub.undeclare()


def start_control(procs, endpoint, robots, instance, *extra):
    p = procs(
        "control", "--robots", robots, "--connect", endpoint, "--instance", instance, *extra,
        name=f"control-{instance}",
    )
    return p


def wait_ready(session, p, instance, timeout=40.0):
    assert bus.wait_alive(session, keys.alive("control", instance), timeout), p.output()


def offline_measured_error(delay_s: float, window_s: float) -> tuple[float, float]:
    """(rms, max) of |reference(t_capture) - measured| over the first `window_s` of the
    control-core's offline experiment, same scenario and delay, mean over seeds."""
    from soccer.tools.experiment import Scenario, run_experiment

    sc = Scenario(controllers=("pfc-delay",), delays_s=(delay_s,), seeds=3)
    rms, mx = [], []
    for r in run_experiment(sc):
        t = np.asarray(r["series"]["t"])
        e = np.asarray(r["series"]["measured_error_m"])[t <= window_s]
        rms.append(float(np.sqrt(np.mean(e**2))))
        mx.append(float(e.max()))
    return float(np.mean(rms)), float(np.mean(mx))


def drive_paper_scenario(session, procs, endpoint, instance, delay):
    """Goal set before control starts (late join), closed loop to (2, 2, 90 deg).

    Returns (live (rms, max) measured tracking error, harness overload stats)."""
    from soccer.control.reference import plan_reference

    web = GoalServer(session, GoalStore())
    web.set(Goal(robot_id=0, x=GOAL[0], y=GOAL[1], theta=GOAL[2], controller="pfc-delay"))
    tel = Telemetries(session)
    h = PlantHarness(endpoint, [0], np.zeros((1, 3)), delay_s=delay).start()
    try:
        p = start_control(procs, endpoint, "0", instance, "--delay-ms", str(delay * 1e3))
        wait_ready(session, p, instance)
        assert wait_until(lambda: tel.state(0) == "tracking", 15), p.output()
        assert wait_until(lambda: tel.state(0) == "holding", 40), (tel.state(0), p.output())
        final = h.pose_of(0)
        assert math.hypot(final[0] - GOAL[0], final[1] - GOAL[1]) < 0.06, final
        assert {m.controller for m in tel.of(0)} == {"pfc-delay"}
        window = plan_reference(np.zeros(3), np.array(GOAL), 0.0).t_end + 1.0
        ms = tel.of(0)
        t0 = next(m.t for m in ms if m.state == "tracking")
        e = np.array(
            [m.tracking_error for m in ms if m.t - t0 <= window and m.tracking_error is not None]
        )
        p.stop()
        return (float(np.sqrt(np.mean(e**2))), float(e.max())), h.overload()
    finally:
        h.close()
        tel.close()
        web.undeclare()


@pytest.mark.slow
def test_late_joiner_drives_the_paper_scenario_over_zenoh(router_endpoint, session, procs):
    """Must show 1 and 4: tracking error within 1.5x of the offline experiment's."""
    from soccer.control.reference import plan_reference

    delay = 0.15
    window = plan_reference(np.zeros(3), np.array(GOAL), 0.0).t_end + 1.0
    offline = offline_measured_error(delay, window)
    live, load = drive_paper_scenario(session, procs, router_endpoint, "lj", delay)
    print(f"tracking error (rms, max) m: live {live}, offline {offline}; harness {load}")
    # one run, no retry: the harness integrates the plant on the wall clock exactly
    # (tests/control/harness.py), so its own lateness does not show as tracking error
    assert live[0] <= 1.5 * offline[0], (live, offline, load)
    assert live[1] <= 1.5 * offline[1], (live, offline, load)


@pytest.mark.slow
def test_stale_pose_zeroes_within_two_periods_and_resumes(router_endpoint, session, procs):
    """Must show 2 (and a goal DELETE -> idle)."""
    delay_ms, stale_ms = 50.0, 100.0
    web = GoalServer(session, GoalStore())
    tel = Telemetries(session)
    h = PlantHarness(router_endpoint, [3], np.array([[0.0, 0.0, 0.0]]),
                     delay_s=delay_ms / 1e3).start()
    try:
        p = start_control(
            procs, router_endpoint, "3", "st", "--delay-ms", str(delay_ms), "--stale-ms",
            str(stale_ms),
        )
        wait_ready(session, p, "st")
        session.put(keys.pose(3), b"{not json")  # bad input: counted, dropped, no crash
        session.put(keys.goal(3), b'{"robot_id": 3, "x": 1e999, "y": 0, "theta": 0}')
        web.set(Goal(robot_id=3, x=2.5, y=0.0, theta=0.0, max_speed=0.3))
        assert wait_until(
            lambda: any(not c.stop and abs(c.v) > 0.01 for _, c in h.cmds_of(3)), 15
        ), p.output()
        h.publishing.clear()
        assert wait_until(lambda: tel.state(3) == "stale", 10), p.output()
        threshold = float(h.last_capture()[0]) + (delay_ms + stale_ms) / 1e3

        def cmds_after() -> list:
            return [c for _, c in h.cmds_of(3) if c.t_issue > threshold]

        # cmd and telemetry travel on different keys: the stale tick's cmd may land just after
        # its telemetry, so wait for it (bounded) instead of reading the list at once
        assert wait_until(lambda: bool(cmds_after()), 5), p.output()
        after = cmds_after()
        assert after[0].stop and after[0].v == 0.0
        # the first tick past the threshold already stops (allow one skipped tick on load)
        assert after[0].t_issue - threshold <= 2 * PERIOD, after[0].t_issue - threshold
        assert all(c.omega_left == 0 and c.omega_right == 0 for c in after)
        n_before = len(h.cmds_of(3))
        h.publishing.set()
        assert wait_until(
            lambda: any(not c.stop for _, c in h.cmds_of(3)[n_before:]), 10
        ), p.output()
        assert wait_until(lambda: tel.state(3) == "tracking", 5)
        web.clear(3)  # a DELETE on the goal key
        assert wait_until(lambda: tel.state(3) == "idle", 5)
        out = p.output()
        assert "dropped pose" in out and "dropped goal" in out and p.alive()
    finally:
        h.close()
        tel.close()
        web.undeclare()


@pytest.mark.slow
def test_two_instances_estop_and_overlap_refused(router_endpoint, session, procs):
    """Must show 3 and 5: disjoint instances both drive; e-stop zeroes all; overlap refused."""
    ids = [0, 1, 2, 3]
    web = GoalServer(session, GoalStore())
    tel = Telemetries(session)
    start = np.array([[0.0, -0.4 + 0.3 * i, 0.0] for i in ids])
    h = PlantHarness(router_endpoint, ids, start, delay_s=0.05).start()
    try:
        a = start_control(procs, router_endpoint, "0-1", "a", "--delay-ms", "50")
        b = start_control(  # the other trigger mode, side by side
            procs, router_endpoint, "2,3", "b", "--delay-ms", "50", "--trigger", "frame"
        )
        wait_ready(session, a, "a")
        wait_ready(session, b, "b")
        dup = start_control(procs, router_endpoint, "1-2", "dup")
        assert wait_until(lambda: not dup.alive(), 30)
        assert dup.p.returncode == 3 and "already claimed" in dup.output(), dup.output()
        assert "[1, 2]" in dup.output()
        for i in ids:
            web.set(Goal(robot_id=i, x=2.5, y=start[i, 1], theta=0.0, max_speed=0.3))
        moving = lambda i: any(not c.stop and abs(c.v) > 0.01 for _, c in h.cmds_of(i))  # noqa: E731
        assert wait_until(lambda: all(moving(i) for i in ids), 15), (a.output(), b.output())
        assert {tel.of(i)[-1].instance for i in ids} == {"a", "b"}
        t_e = time.time()
        bus.put(session, keys.ESTOP, Estop(active=True, reason="test", t=t_e))
        stopped = lambda i: any(c.stop and c.t_issue >= t_e for _, c in h.cmds_of(i))  # noqa: E731
        assert wait_until(lambda: all(stopped(i) for i in ids), 5)
        for i in ids:
            after = [c for _, c in h.cmds_of(i) if c.t_issue >= t_e]
            first = next(c for c in after if c.stop)
            lag_ms = 1e3 * (first.t_issue - t_e)
            print(f"robot {i}: e-stop -> zero cmd issued after {lag_ms:.2f} ms")
            assert first.t_issue - t_e <= PERIOD, first.t_issue - t_e
            assert all(c.stop and c.v == 0 for c in after if c.t_issue >= t_e + PERIOD)
        assert wait_until(lambda: all(tel.state(i) == "estop" for i in ids), 5)
        bus.put(session, keys.ESTOP, Estop(active=False, reason="", t=time.time()))
        assert wait_until(lambda: all(tel.state(i) == "tracking" for i in ids), 10)
        b.stop()
        m = re.search(r"\((\d+) frame-triggered\)", b.log_path.read_text())
        assert m and int(m.group(1)) > 10, b.log_path.read_text()
    finally:
        h.close()
        tel.close()
        web.undeclare()


def test_settings_from_toml_env_and_cli(tmp_path, monkeypatch):
    from soccer.control.settings import ControlSettings
    from soccer.fabric.config import load_settings

    f = tmp_path / "c.toml"
    f.write_text('[control]\nrobots = "4-6"\nperiod_ms = 10.0\nstale_ms = 300\n')
    monkeypatch.setenv("SOCCER_STALE_MS", "200")
    st = load_settings(ControlSettings, f, section="control", delay_ms=800.0)
    assert st.robot_ids() == [4, 5, 6] and st.period_ms == 10.0
    assert st.stale_ms == 200.0 and st.delay_ms == 800.0
    lp = st.loop_params()
    assert lp.supervisor.max_pose_age_s == pytest.approx(1.0) and lp.period_s == 0.01


def test_cli_rejects_bad_robot_ids(procs, router_endpoint):
    p = procs("control", "--robots", "30-40", "--connect", router_endpoint)
    assert wait_until(lambda: not p.alive(), 30)
    assert p.p.returncode == 2 and "robot ids must be 0..31" in p.output(), p.output()


def test_late_joiner_takes_an_active_estop(router_endpoint, session, procs):
    """An instance started while the e-stop is active (served by a queryable) stays stopped."""
    from soccer.kernel.messages import encode

    def on_query(q):
        q.reply(keys.ESTOP, encode(Estop(active=True, reason="latched")), encoding=bus.JSON)

    qbl = session.declare_queryable(keys.ESTOP, on_query)
    tel = Telemetries(session)
    try:
        p = start_control(procs, router_endpoint, "9", "le")
        wait_ready(session, p, "le")
        assert wait_until(lambda: tel.state(9) is not None, 15), p.output()
        assert {m.state for m in tel.of(9)} == {"estop"}, p.output()
        bus.put(session, keys.ESTOP, Estop(active=False))
        assert wait_until(lambda: tel.state(9) == "idle", 5)
    finally:
        tel.close()
        qbl.undeclare()


def test_overlapping_instances_started_together_leave_exactly_one(router_endpoint, session, procs):
    a = start_control(procs, router_endpoint, "5-6", "sim-a")
    b = start_control(procs, router_endpoint, "6-7", "sim-b")
    # whichever order they really started in, exactly one keeps running
    assert wait_until(lambda: a.alive() != b.alive(), 40), (a.output(), b.output())
    assert wait_until(lambda: bool(bus.alive_tokens(session, keys.alive("control", "*"))), 10)
    loser = a if not a.alive() else b
    assert loser.p.returncode == 3 and "already claimed" in loser.output(), loser.output()


def test_simultaneous_claim_the_greater_name_backs_off(router_endpoint, session):
    """The race check_claims cannot see: a rival's holder token appears while we declare."""
    from soccer.control.service import ClaimError, ControlService, ControlSettings

    rival = session.liveliness().declare_token(keys.claim_holder(6, "inst-b"))
    try:
        with bus.open_session([router_endpoint]) as s2:
            loser = ControlService(
                s2, ControlSettings(robots="6", instance="inst-c", connect=[router_endpoint])
            )
            with pytest.raises(ClaimError, match=r"robots \[6\].*inst-b"):
                loser.declare()
            assert not loser._decls  # everything it declared was withdrawn
            winner = ControlService(
                s2, ControlSettings(robots="6", instance="inst-a", connect=[router_endpoint])
            )
            winner.declare()  # the rival (inst-b) is the one to back off
            winner.undeclare()
    finally:
        rival.undeclare()
