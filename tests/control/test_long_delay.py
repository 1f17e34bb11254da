"""Must show 1 (issue 11): live at long camera delays.

A real router, `soccer-host control` as a process with SOCCER_DELAY_MS set to the delay,
and the pure plant behind a camera delay line as the robot and camera
(tests/control/harness.py). The goal (2, 2, 90 deg) is set after the first pose has
arrived, as a new user would: the robot reaches it within 15 s, ends within 2 cm, and its
tracking error (telemetry: reference at the frame's capture time vs the measured pose)
stays within 5 cm.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Goal
from tests.conftest import wait_until
from tests.control.harness import PlantHarness
from tests.control.test_service import GOAL, Telemetries, wait_ready


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("delay_s", [2.0, 0.8])
def test_reaches_the_goal_behind_a_long_camera_delay(router_endpoint, session, procs, delay_s):
    tel = Telemetries(session)
    h = PlantHarness(session, [0], np.zeros((1, 3)), delay_s=delay_s, seed=11).start()
    inst = f"long{int(delay_s * 1e3)}"
    try:
        p = procs("control", "--robots", "0", "--connect", router_endpoint, "--instance", inst,
                  env={"SOCCER_DELAY_MS": f"{delay_s * 1e3:g}"}, name=f"control-{inst}")
        wait_ready(session, p, inst)
        # the first pose has come through the delay line (the service says `idle`, not stale)
        assert wait_until(lambda: tel.state(0) == "idle", delay_s + 15), p.output()
        bus.put(session, keys.goal(0), Goal(robot_id=0, x=GOAL[0], y=GOAL[1], theta=GOAL[2]))
        t_set = tel.of(0)[-1].t
        assert wait_until(lambda: tel.state(0) == "tracking", 5), p.output()
        assert wait_until(lambda: tel.state(0) == "holding", 15), (tel.state(0), p.output())
        ms = tel.of(0)
        t_hold = next(m.t for m in ms if m.state == "holding" and m.t > t_set)
        final = h.pose_of(0)
        err = [m.tracking_error for m in ms if m.state == "tracking"
               and m.tracking_error is not None]
        load = h.overload()
        print(f"delay {delay_s} s: holding after {t_hold - t_set:.2f} s, final {final}, "
              f"max tracking error {max(err) * 100:.2f} cm, harness {load}")
        assert t_hold - t_set <= 15.0
        assert math.hypot(final[0] - GOAL[0], final[1] - GOAL[1]) <= 0.02, final
        assert max(err) <= 0.05, max(err)
        p.stop()
    finally:
        h.close()
        tel.close()
