"""Controllers: the common step interface, NaN rows, reset, limits."""

from __future__ import annotations

import numpy as np
import pytest

from soccer.control.controllers import CONTROLLER_NAMES, ControlParams, make_controller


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


def _pfc_delay_response(dy: float, dx: float = 0.0, **kw):
    p = ControlParams(**kw)
    c = make_controller("pfc-delay", 1, p)
    out = c.step(0.0, np.array([[0.0, dy, 0.0]]), np.array([0.0]),
                 np.array([[dx, 0.0, 0.0]]), np.array([[0.5, 0.0]]), np.array([[2.0, 0, 0]]))
    return float(out.v[0]), float(out.omega[0])


def test_pfc_delay_correction_is_proportional_near_zero_with_the_ze_rule():
    """With the added (ZE, ZE) rule the fuzzy correction is a smooth, odd function of a small
    lateral error; Table I as printed (no ZE/ZE rule) answers a 0.1 mm error with a surge."""
    v1, w1 = _pfc_delay_response(1e-4)
    v2, w2 = _pfc_delay_response(1e-3)
    _, w3 = _pfc_delay_response(-1e-3)
    assert w1 < 0 and w2 < 0 and w3 == pytest.approx(-w2)  # steer back towards the path
    assert 5 * abs(w1) < abs(w2) < 15 * abs(w1)  # about proportional (10x error, ~10x output)
    assert abs(v1 - 0.5) < 0.02  # on the path: the feedforward speed, no surge
    _, w_lit = _pfc_delay_response(1e-4, pfc_ze_rule=False)
    assert abs(w_lit) > 3 * abs(w1)
    # 0.1 mm behind the reference: a 0.67 m/s surge without the rule, ~0 with it
    v_ze, _ = _pfc_delay_response(0.0, dx=1e-4)
    v_lit, _ = _pfc_delay_response(0.0, dx=1e-4, pfc_ze_rule=False)
    assert abs(v_ze - 0.5) < 0.01 and v_lit > 1.0


def test_pfc_delay_lateral_term_fades_at_rest():
    """At rest (v_r = 0) a lateral offset cannot be removed by steering: no heading bias."""
    p = ControlParams()
    for fade, expect_turn in ((p.pfc_lateral_fade_mps, False), (0.0, True)):
        c = make_controller("pfc-delay", 1, ControlParams(pfc_lateral_fade_mps=fade))
        out = c.step(0.0, np.array([[0.0, 0.005, 0.0]]), np.array([0.0]),
                     np.zeros((1, 3)), np.zeros((1, 2)), np.zeros((1, 3)))
        assert (abs(float(out.omega[0])) > 0.1) == expect_turn
