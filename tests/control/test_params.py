"""soccer.control.params.loop_params: the one place settings + robot model become loop params."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from soccer.control.controllers import ControlParams
from soccer.control.params import history_for, loop_params
from soccer.control.settings import ControlSettings
from soccer.kernel.robot import RobotParams
from soccer.tools.experiment import Scenario, experiment_params


def test_history_covers_the_oldest_accepted_pose():
    """Issue 11: the live history stayed 1.5 s at a 2 s delay."""
    for delay in (0.15, 0.8, 2.0, 5.0):
        lp = loop_params(expected_delay_s=delay)
        assert lp.control is not None
        assert lp.control.history_s >= lp.supervisor.max_pose_age_s + lp.period_s
        assert lp.control.history_s >= 1.5
    assert history_for(2.25, 1 / 60) == pytest.approx(2.25 + 2 / 60)


def test_planner_limits_are_the_robots():
    fast = RobotParams(max_wheel_speed=150.0, wheel_base=0.08)
    lp = loop_params(fast, ref_max_speed=1.2, ref_max_accel=2.0)
    assert lp.planner.wheel_rim_speed == pytest.approx(fast.max_speed)
    assert lp.planner.wheel_base == pytest.approx(0.08)
    assert (lp.planner.max_speed, lp.planner.max_accel) == (1.2, 2.0)
    assert lp.control is not None and lp.control.robot == fast


def test_service_and_experiment_agree_on_the_same_inputs():
    st = ControlSettings(delay_ms=2000.0, controller="kanayama", goal_tol_m=0.0,
                         goal_tol_deg=0.0)
    sc = Scenario(controllers=("kanayama",), delays_s=(2.0,), slip=RobotParams().slip)
    assert st.loop_params() == experiment_params(sc)


def test_gains_kept_and_bad_values_refused():
    lp = loop_params(control=ControlParams(kanayama_kx=3.0), actuation_delay_s=0.004)
    assert lp.control is not None and lp.control.kanayama_kx == 3.0
    assert lp.control.actuation_delay_s == 0.004
    with pytest.raises(ValueError, match="actuation delay"):
        loop_params(actuation_delay_s=0.02)
    with pytest.raises(ValueError, match="max_speed"):
        loop_params(ref_max_speed=0.0)
    with pytest.raises(ValueError, match="expected_delay_s"):
        loop_params(expected_delay_s=math.inf)
    with pytest.raises(ValueError, match="unknown controller"):
        loop_params(controller="lqr")
    assert replace(lp, period_s=0.01).period_s == 0.01
    assert np.isclose(lp.supervisor.goal_tol_rad, math.radians(10))


def test_long_delay_schedules_start_above_one_second():
    from soccer.control.params import LONG_DELAY_S, delay_heading_gain, delay_speed_cap

    for d in (0.0, 0.15, 0.8, LONG_DELAY_S):
        lp = loop_params(expected_delay_s=d)
        assert lp.control is not None and lp.control.correction_gain_theta == 0.5
        assert lp.planner.max_speed == 0.8 and lp.planner.speed_cap == math.inf
    lp = loop_params(expected_delay_s=2.0)
    assert lp.control is not None
    assert lp.control.correction_gain_theta == pytest.approx(0.125)
    assert lp.planner.max_speed == pytest.approx(0.8 * 0.5**0.75)
    # a goal's own speed is capped too; an explicit heading gain is kept
    tr = lp.planner.plan(np.zeros(3), np.array([3.0, 0.0, 0.0]), 0.0, max_speed=1.5)
    assert tr.node_v.max() <= lp.planner.speed_cap + 1e-9
    kept = loop_params(expected_delay_s=2.0, control=ControlParams(correction_gain_theta=0.4))
    assert kept.control is not None and kept.control.correction_gain_theta == 0.4
    assert loop_params(expected_delay_s=2.0, slow_down=False).planner.max_speed == 0.8
    assert delay_speed_cap(4.0) < delay_speed_cap(2.0) < 0.8
    assert delay_heading_gain(4.0, 0.5) < delay_heading_gain(2.0, 0.5) < 0.5
