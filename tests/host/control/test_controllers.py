"""Controllers: the common step interface, NaN rows, reset, limits."""

from __future__ import annotations

import numpy as np
import pytest

from host.control.controllers import CONTROLLER_NAMES, ControlParams, make_controller


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_step_interface_and_limits(name):
    p = ControlParams()
    c = make_controller(name, 3, p)
    assert c.name == name
    pose = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ref = np.array([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [-5.0, 5.0, 3.0]])
    vel = np.array([[0.5, 0.0], [0.5, 0.0], [2.0, 6.0]])
    goal = np.tile([2.0, 2.0, np.pi / 2], (3, 1))
    out = c.step(1.0, pose, np.array([0.9, 0.9, 0.9]), ref, vel, goal)
    for arr in (out.v, out.omega, out.omega_left, out.omega_right):
        assert arr.shape == (3,) and np.all(np.isfinite(arr))
    assert out.predicted.shape == (3, 3) and out.error.shape == (3, 4)
    # NaN row -> zero command, NaN diagnostics
    assert out.v[1] == 0 and out.omega[1] == 0 and out.omega_left[1] == 0
    assert np.all(np.isnan(out.error[1])) and np.all(np.isnan(out.compensated[1]))
    # reference ahead -> drive forward; wheel limit respected
    assert out.v[0] > 0
    lim = p.robot.max_wheel_speed + 1e-9
    assert np.all(np.abs(out.omega_left) <= lim) and np.all(np.abs(out.omega_right) <= lim)
    c.reset(np.array([True, True, True]))
    out2 = c.step(1.0 + p.period_s, pose, np.array([0.95] * 3), ref, vel, goal)
    assert np.all(np.isfinite(out2.v))


def test_unknown_controller():
    with pytest.raises(ValueError):
        make_controller("lqr", 1, ControlParams())


def test_delay_aware_uses_commands_since_capture():
    """pfc-delay: a robot measured 0.5 s ago after driving forward is predicted ahead."""
    p = ControlParams()
    c = make_controller("pfc-delay", 1, p)
    goal = np.array([[2.0, 0.0, 0.0]])
    for k in range(60):
        t = k * p.period_s
        out = c.step(t, np.zeros((1, 3)), np.array([0.0]), np.array([[0.6, 0, 0]]),
                     np.array([[0.0, 0.0]]), goal)
    assert out.compensated[0, 0] > 0.05  # it knows the commands it sent since t_capture
    lit = make_controller("pfc", 1, p)
    for k in range(60):
        out_l = lit.step(k * p.period_s, np.zeros((1, 3)), np.array([0.0]),
                         np.array([[0.6, 0, 0]]), np.array([[0.0, 0.0]]), goal)
    assert out_l.compensated[0, 0] < out.compensated[0, 0]  # literal: one period only
