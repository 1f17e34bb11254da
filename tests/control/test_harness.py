"""The plant harness (tests/control/harness.py) is immune to stalls of the test process.

CI once saw the in-thread harness stalled 0.6 s (the test process held its GIL): commands
were received and applied 0.6 s late and the live test at 0.8 s reported a 27 cm "tracking
error" that was the harness's, not control's. Reproduced by holding the GIL in the test
process mid-path: 80 cm with the in-thread harness, 1.3 cm with the plant in its own
process (the harness now).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Goal
from tests.conftest import wait_until
from tests.control.harness import PlantHarness
from tests.control.test_service import GOAL, Telemetries, wait_ready


def _hold_the_gil(seconds: float) -> float:
    """Run C code that keeps the GIL for about `seconds` (a long builtin sum); returns
    how long it held it."""
    t0 = time.monotonic()
    n = 1_000_000
    sum(range(n))
    per = max(time.monotonic() - t0, 1e-6) / n
    t1 = time.monotonic()
    sum(range(int(seconds / per)))
    return time.monotonic() - t1


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_stalled_test_process_does_not_hold_back_the_plant(router_endpoint, session, procs):
    tel = Telemetries(session)
    h = PlantHarness(router_endpoint, [0], np.zeros((1, 3)), delay_s=0.8, seed=13).start()
    try:
        p = procs("control", "--robots", "0", "--connect", router_endpoint, "--instance",
                  "stall", env={"SOCCER_DELAY_MS": "800"}, name="control-stall")
        wait_ready(session, p, "stall")
        assert wait_until(lambda: tel.state(0) == "idle", 15), p.output()
        bus.put(session, keys.goal(0), Goal(robot_id=0, x=GOAL[0], y=GOAL[1], theta=GOAL[2]))
        # under way, then the test process stalls three times
        assert wait_until(lambda: math.hypot(*h.pose_of(0)[:2]) > 0.5, 15), p.output()
        held = []
        for _ in range(3):
            held.append(_hold_the_gil(0.6))
            t_end = time.monotonic()
            # 0.3 s between the stalls (the scenario, not a synchronisation)
            assert wait_until(lambda t_end=t_end: time.monotonic() - t_end >= 0.3, 2, poll_s=0.05)
        assert wait_until(lambda: tel.state(0) == "holding", 15), (tel.state(0), p.output())
        final = h.pose_of(0)
        err = tel.tracking_errors(0)
        load = h.overload()
        print(f"GIL held {[round(x, 2) for x in held]} s; max tracking error "
              f"{max(err) * 100:.2f} cm; harness {load}")
        assert max(held) >= 0.4, held  # the stalls happened
        assert load["max_gap_ms"] < 200.0, load  # the plant did not notice it
        assert math.hypot(final[0] - GOAL[0], final[1] - GOAL[1]) <= 0.02, final
        assert max(err) <= 0.05, max(err)
        p.stop()
    finally:
        h.close()
        tel.close()
