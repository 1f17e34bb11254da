"""End to end through real processes: router (in-process), `soccer-host radio`, `soccer-host
simbot`, over UDP (with a fault-injecting proxy) and over a pty serial pair with COBS."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, Feedback, Truth
from soccer.radio.faults import FaultConfig
from tests.conftest import free_port, wait_until
from tests.radio.e2e_helpers import FaultProxy, Recorder, final_json
from tests.radio.ptybridge import PtyBridge

pytestmark = pytest.mark.slow

V_CMD = 0.4  # m/s: both wheels at 20 rad/s with r = 0.02 m


class Commander:
    """Publishes robot 0's cmd at 60 Hz from a thread; remembers the seqs it sent."""

    def __init__(self, session, wheels: tuple[float, float] = (20.0, 20.0)) -> None:  # noqa: ANN001
        self.session = session
        self.wheels = wheels
        self.seqs: set[int] = set()
        self.stop = threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        pub = bus.Publisher(self.session, keys.cmd(0))
        k = 0
        while not self.stop.wait(1 / 60):
            wl, wr = self.wheels
            pub.put(Cmd(robot_id=0, seq=k, omega_left=wl, omega_right=wr, v=0.02 * (wl + wr) / 2,
                        omega=0.0, t_issue=time.time(), t_capture=None))
            self.seqs.add(k)
            k += 1

    def close(self) -> None:
        self.stop.set()
        self.t.join(2)


def _robot0(truth: list[Truth]) -> np.ndarray:
    """(n, 5) t, x, y, theta, v of robot 0."""
    return np.array([(m.t, m.robots[0].x, m.robots[0].y, m.robots[0].theta, m.robots[0].v)
                     for m in truth])


def _start(procs, router_endpoint: str, link_radio: str, link_sim: str, *extra_radio: str):  # noqa: ANN001, ANN202
    sim = procs("simbot", "--robots", "2", "--radio", link_sim, "--no-camera", "--connect",
                router_endpoint, "--start", "0,0,0;1.5,1.5,90", "--seed", "3", name="simbot")
    radio = procs("radio", "--link", link_radio, "--connect", router_endpoint, "--robots", "0-1",
                  *extra_radio, name="radio")
    return sim, radio


def _check_follows(truth: list[Truth], t_cmd: float, wheels: tuple[float, float] = (20.0, 20.0),
                   ) -> None:
    """Commands ran from t_cmd for >= 3 s: in the window [t_cmd + 1, t_cmd + 3] the truth
    must agree with the robot model: body speed and yaw rate as eq. (3) gives for the
    commanded wheel speeds, and the pose where exact unicycle integration puts it."""
    from soccer.kernel.kinematics import unicycle_step, wheels_to_body

    v_arr, w_arr = wheels_to_body(np.array([wheels[0]]), np.array([wheels[1]]))
    v_exp, w_exp = float(np.ravel(v_arr)[0]), float(np.ravel(w_arr)[0])
    r = _robot0(truth)
    w = np.array([(m.t, m.robots[0].omega) for m in truth])
    sel = (r[:, 0] > t_cmd + 1.0) & (r[:, 0] < t_cmd + 3.0)
    moving = r[sel]
    assert len(moving) > 20, "no truth while moving"
    assert abs(np.median(moving[:, 4]) - v_exp) < 0.03, (np.median(moving[:, 4]), v_exp)
    assert abs(np.median(w[sel, 1]) - w_exp) < 0.05 * abs(w_exp) + 0.05
    # pose after 1 s predicted from the pose at the window start (slip noise is a few %)
    k1 = int(np.searchsorted(moving[:, 0], moving[0, 0] + 1.0))
    dt = moving[k1, 0] - moving[0, 0]
    pred = unicycle_step(moving[0:1, 1:4], np.array([v_exp]), np.array([w_exp]), dt)[0]
    err = np.hypot(*(pred[:2] - moving[k1, 1:3]))
    assert err < 0.1 * v_exp * dt + 0.02, (pred, moving[k1], err)


def test_udp_end_to_end_with_loss_corruption_duplication(procs, router_endpoint, session) -> None:  # noqa: ANN001
    robot_port = free_port(2)
    faults = FaultConfig(loss=0.3, corrupt=0.1, duplicate=0.1, reorder=0.05)
    proxy = FaultProxy(robot_port, faults, faults, seed=11)
    truth, fb = Recorder(), Recorder()
    bus.subscribe(session, keys.TRUTH, Truth, truth)
    bus.subscribe(session, keys.ALL_FEEDBACK, Feedback, fb)
    sim, radio = _start(procs, router_endpoint, f"udp://127.0.0.1:{proxy.port}",
                        f"udp://127.0.0.1:{robot_port}")
    try:
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 60), sim.output()
        assert bus.wait_alive(session, keys.alive("radio", "0"), 60), radio.output()
        cmd = Commander(session)
        t_cmd = time.time()
        assert wait_until(lambda: any(m.t > t_cmd + 3.0 for m in truth.snapshot()), 30)
        cmd.close()
        radio.stop()
        time.sleep(0.2)
        proxy.forward = False
        sim.stop()
    finally:
        proxy.close()
    rs = final_json(radio.log_path.read_text(), "radio final stats:")
    ss = final_json(sim.log_path.read_text(), "simbot final stats:")
    tr = [m for m in truth.snapshot() if m.t > t_cmd]
    _check_follows(tr, t_cmd)
    # robot 1 was never commanded: it never moved
    assert all(abs(m.robots[1].x - 1.5) < 1e-9 and m.robots[1].v == 0 for m in tr)
    d, u = proxy.down.counts, proxy.up.counts
    assert d.corrupted > 5 and d.dropped > 30 and d.duplicated > 3 and u.corrupted > 3
    # no corrupted packet is ever applied: the robots dropped exactly the corrupted copies ...
    assert ss["rx_bad"] == d.corrupted
    assert sum(ss["malformed"].values()) == d.corrupted
    # ... and applied at most one per distinct intact packet that reached them
    assert ss["applied_per_robot"]["0"] <= d.offered - d.dropped
    # feedback only ever reports commands that control actually sent
    fbs = [m for m in fb.snapshot() if m.robot_id == 0]
    assert fbs and {m.last_seq for m in fbs} <= cmd.seqs
    # stats count right
    assert rs["packets_sent"] == d.offered
    assert rs["packets_received"] == u.delivered
    assert rs["corrupt"] == u.corrupted
    r0 = next(r for r in rs["robots"] if r["robot_id"] == 0)
    assert r0["sent"] == proxy.down_with[0]
    assert r0["corrupt"] <= d.corrupted and r0["corrupt"] >= 0.8 * d.corrupted
    assert r0["acked"] + r0["lost"] <= r0["sent"] <= r0["acked"] + r0["lost"] + 30
    # acked = the robot applied it and its feedback got back intact: ~0.7*0.9 each way
    assert 0.25 < r0["acked"] / r0["sent"] < 0.6, r0


def test_udp_watchdog_stops_robot_when_link_goes_silent(procs, router_endpoint, session) -> None:  # noqa: ANN001
    robot_port = free_port(2)
    proxy = FaultProxy(robot_port, FaultConfig(), FaultConfig(), seed=0)
    truth = Recorder()
    bus.subscribe(session, keys.TRUTH, Truth, truth)
    sim, radio = _start(procs, router_endpoint, f"udp://127.0.0.1:{proxy.port}",
                        f"udp://127.0.0.1:{robot_port}")
    try:
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 60), sim.output()
        assert bus.wait_alive(session, keys.alive("radio", "0"), 60), radio.output()
        cmd = Commander(session, wheels=(5.0, 5.0))  # 0.1 m/s
        t_cmd = time.time()
        assert wait_until(lambda: any(m.t > t_cmd + 1.5 and m.robots[0].v > 0.09
                                      for m in truth.snapshot()), 30)
        proxy.forward = False  # the radio link goes silent (commands keep being published)
        t_cut = time.time()
        assert wait_until(lambda: any(m.t > t_cut + 1.0 for m in truth.snapshot()), 10)
        cmd.close()
    finally:
        proxy.close()
    t_last = proxy.last_down_t
    assert t_cut - 0.1 < t_last <= t_cut + 0.05
    r = _robot0([m for m in truth.snapshot() if m.t > t_cut - 0.5])
    rest = r[(r[:, 0] > t_last) & (np.abs(r[:, 4]) < 1e-3)]
    assert len(rest), "robot never came to rest"
    t_rest = rest[0, 0] - t_last
    slowing = r[(r[:, 0] > t_last) & (r[:, 4] < 0.098)]
    t_slow = slowing[0, 0] - t_last
    # watchdog 100 ms, then the ramp at the motors' limit (0.1 m/s at 3 m/s^2 = 33 ms) and the
    # motor lag; generous slack for a loaded machine (the cut time is taken in this process)
    assert t_rest < 0.1 + 0.033 + 0.25, t_rest
    after = r[r[:, 0] > t_cut + t_rest + 0.3]
    assert np.all(np.abs(after[:, 4]) < 1e-3)
    # the wheels start to slow once the watchdog fired (100 ms) plus a physics step (5 ms)
    assert 0.1 - 0.02 < t_slow < 0.1 + 0.005 + 0.1, t_slow
    print(f"after the last command packet: slowing at {t_slow * 1000:.0f} ms, "
          f"at rest (|v| < 1 mm/s) at {t_rest * 1000:.0f} ms")


def test_serial_pty_cobs_end_to_end_with_faults(procs, router_endpoint, session) -> None:  # noqa: ANN001
    bridge = PtyBridge(flip_prob=0.005, garbage_prob=0.05, seed=5)
    truth, fb = Recorder(), Recorder()
    bus.subscribe(session, keys.TRUTH, Truth, truth)
    bus.subscribe(session, keys.ALL_FEEDBACK, Feedback, fb)
    sim, radio = _start(procs, router_endpoint, f"serial://{bridge.paths[0]}?baud=1000000",
                        f"serial://{bridge.paths[1]}?baud=1000000",
                        "--faults", "loss=0.3,duplicate=0.1,corrupt=0.05", "--fault-seed", "2")
    try:
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 60), sim.output()
        assert bus.wait_alive(session, keys.alive("radio", "0"), 60), radio.output()
        cmd = Commander(session, wheels=(10.0, 20.0))  # an arc: 0.3 m/s, 3.08 rad/s
        t_cmd = time.time()
        assert wait_until(lambda: any(m.t > t_cmd + 3.0 for m in truth.snapshot()), 30)
        cmd.close()
        radio.stop()
        sim.stop()
    finally:
        bridge.close()
    rs = final_json(radio.log_path.read_text(), "radio final stats:")
    ss = final_json(sim.log_path.read_text(), "simbot final stats:")
    _check_follows(truth.snapshot(), t_cmd, wheels=(10.0, 20.0))
    assert bridge.flipped > 5 and bridge.garbage > 3
    assert ss["rx_bad"] > 0 and rs["corrupt"] > 0  # damaged frames were seen and dropped
    fbs = [m for m in fb.snapshot() if m.robot_id == 0]
    assert fbs and {m.last_seq for m in fbs} <= cmd.seqs
    r0 = next(r for r in rs["robots"] if r["robot_id"] == 0)
    assert r0["acked"] > 50 and r0["lost"] > 10


def test_simbot_restart_on_an_authenticated_link(procs, router_endpoint, session) -> None:  # noqa: ANN001
    # issue 14 item 10 through the real processes: simbot's feedback counters start at 1 (a
    # robot has no clock); after a restart its robots are heard again at once
    key = "000102030405060708090a0b0c0d0e0f"
    port = free_port(2)
    fbs = Recorder()
    bus.subscribe(session, keys.feedback(0), Feedback, fbs)
    link = f"udp://127.0.0.1:{port}"
    sim = procs("simbot", "--robots", "1", "--radio", link, "--no-camera", "--connect",
                router_endpoint, "--key-hex", key, name="simbot")
    radio = procs("radio", "--link", link, "--connect", router_endpoint, "--robots", "0",
                  "--key-hex", key, name="radio")
    cmd = Commander(session, wheels=(2.0, 2.0))
    try:
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 60), sim.output()
        assert bus.wait_alive(session, keys.alive("radio", "0"), 60), radio.output()
        assert wait_until(lambda: len(fbs.snapshot()) >= 30, 30), radio.output()
        assert sim.stop() == 0
        t_restart = time.time()
        sim2 = procs("simbot", "--robots", "1", "--radio", link, "--no-camera", "--connect",
                     router_endpoint, "--key-hex", key, name="simbot2")
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 60), sim2.output()
        assert wait_until(lambda: sum(f.t > t_restart for f in fbs.snapshot()) >= 30, 30), (
            radio.output())
    finally:
        cmd.close()
    assert radio.stop() == 0
    assert final_json(radio.log_path.read_text(), "radio final stats:")["link_up"] is True
