"""Must show 3 (issue 11): the service's loop path and the experiment's are one loop.

The offline experiment is run with a trace (the measured poses and capture times it fed to
its loop each tick, and the wheel commands it got back). The same pose and goal sequence
is then fed to a control service's loop, built from `ControlSettings` the way the service
builds it, the goal arriving through the service's goal inbox: the commands are the same.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from soccer.control.service import ControlService, ControlSettings
from soccer.kernel.messages import Goal
from soccer.tools.experiment import Scenario, run_experiment


@pytest.mark.parametrize(("controller", "delay_ms"), [("pfc-delay", 800.0), ("pfc-delay", 2000.0),
                                                      ("kanayama", 150.0),
                                                      ("pid", 150.0)])
def test_service_loop_and_experiment_loop_give_the_same_commands(controller, delay_ms):
    goal = (1.5, -0.5, -math.pi / 2)
    sc = Scenario(controllers=(controller,), delays_s=(delay_ms / 1e3,), seeds=1, seed=4,
                  goal=goal, settle_s=0.5)
    (run,) = run_experiment(sc, keep_series=False, keep_trace=True)
    tr = run["trace"]
    assert len(tr["t"]) > 200 and np.abs(tr["cmd"]).max() > 10.0  # it drove

    # the service, as `main` builds it (no session needed before `declare`); the experiment
    # keeps controlling while it settles, which a holding tolerance of 0 says to the service
    st = ControlSettings(robots="0", delay_ms=delay_ms, controller="pfc-delay",
                         goal_tol_m=0.0, goal_tol_deg=0.0)
    svc = ControlService(None, st)  # type: ignore[arg-type]
    svc.goals.offer_fetched({0: Goal(robot_id=0, x=goal[0], y=goal[1], theta=goal[2],
                                     controller=controller)})
    cmds = []
    for k, t in enumerate(tr["t"]):
        svc.apply_goals()
        res = svc.loop.tick(t, tr["pose"][k][None], tr["t_capture"][k][None], False)
        cmds.append((res.omega_left[0], res.omega_right[0]))
    np.testing.assert_allclose(np.array(cmds), tr["cmd"], rtol=0, atol=1e-9)
