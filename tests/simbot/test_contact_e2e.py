"""Must-show 1 (issue 12): two robots driven head-on through `soccer-host radio` and
`soccer-host simbot` (real processes, UDP, a real router) never come closer than 74 mm
centre to centre, and both contacts are counted (truth and simbot's final stats)."""

from __future__ import annotations

import threading
import time

import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Cmd, Truth
from tests.conftest import free_port, wait_until
from tests.radio.e2e_helpers import Recorder, final_json

pytestmark = pytest.mark.slow

WHEELS = 15.0  # rad/s both wheels: 0.3 m/s forward


def _command_both(session, stop: threading.Event) -> None:  # noqa: ANN001
    pubs = [bus.Publisher(session, keys.cmd(i)) for i in (0, 1)]
    k = 0
    while not stop.wait(1 / 60):
        for i, pub in enumerate(pubs):
            pub.put(Cmd(robot_id=i, seq=k, omega_left=WHEELS, omega_right=WHEELS, v=0.3,
                        omega=0.0, t_issue=time.time(), t_capture=None))
        k += 1


def test_head_on_robots_never_interpenetrate(procs, router_endpoint, session) -> None:  # noqa: ANN001
    port = free_port(2)
    truth = Recorder()
    bus.subscribe(session, keys.TRUTH, Truth, truth)
    sim = procs("simbot", "--robots", "2", "--radio", f"udp://127.0.0.1:{port}", "--no-camera",
                "--connect", router_endpoint, "--start", "0,1,0;0.5,1,180", "--seed", "4",
                name="simbot")
    radio = procs("radio", "--link", f"udp://127.0.0.1:{port}", "--connect", router_endpoint,
                  "--robots", "0-1", name="radio")
    stop = threading.Event()
    th = threading.Thread(target=_command_both, args=(session, stop), daemon=True)
    try:
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 60), sim.output()
        assert bus.wait_alive(session, keys.alive("radio", "0"), 60), radio.output()
        th.start()
        t_cmd = time.time()

        def met_and_pushed() -> bool:  # in contact for a while (both still driving)
            return any(m.t > t_cmd + 2.5 and min(r.contacts for r in m.robots) >= 1
                       for m in truth.snapshot())

        assert wait_until(met_and_pushed, 30), sim.output()[-2000:]
    finally:
        stop.set()
        th.join(2)
    radio.stop()
    sim.stop()
    tr = [m for m in truth.snapshot() if m.t > t_cmd]
    gaps = [((m.robots[0].x - m.robots[1].x) ** 2 + (m.robots[0].y - m.robots[1].y) ** 2) ** 0.5
            for m in tr]
    closest = min(gaps)
    assert closest >= 0.074, closest
    assert max(m.robots[0].x for m in tr) > 0.18  # they did drive into each other (met ~0.21)
    assert [r.contacts for r in tr[-1].robots] == [1, 1]
    stats = final_json(sim.log_path.read_text(), "simbot final stats:")
    assert stats["contacts_per_robot"] == {"0": 1, "1": 1}
    print(f"closest centres {closest * 1000:.1f} mm over {len(tr)} truth messages")
