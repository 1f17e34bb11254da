"""Robot model: limits, lag, slip, exact integration, determinism."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.kernel.kinematics import body_to_wheels, unicycle_step
from soccer.kernel.robot import RobotParams, body_velocity, initial_state, plant_step


def run(cmd, seconds, dt=0.001, params=RobotParams(slip=0.0), seed=0, wheels=None):
    rng = np.random.default_rng(seed)
    cmd = np.atleast_2d(np.asarray(cmd, float))
    st_ = initial_state(np.zeros((cmd.shape[0], 3)))
    if wheels is not None:
        st_.wheels[:] = wheels
    for _ in range(int(round(seconds / dt))):
        st_ = plant_step(st_, cmd, dt, params, rng)
    return st_


def test_initial_state_at_rest():
    s = initial_state([[1.0, 2.0, 0.5], [0.0, 0.0, 0.0]])
    assert s.pose.shape == (2, 3) and np.all(s.wheels == 0)
    v, w = body_velocity(s, RobotParams())
    assert np.all(v == 0) and np.all(w == 0)


def test_wheel_limit_and_accel_limit():
    p = RobotParams(slip=0.0)
    s = run([[500.0, 500.0]], 2.0, params=p)
    assert np.allclose(s.wheels, p.max_wheel_speed)
    # accel limit: after 0.1 s the rim speed is at most max_accel * 0.1
    s = run([[100.0, 100.0]], 0.1, params=p)
    assert np.all(s.wheels * p.wheel_radius <= p.max_accel * 0.1 + 1e-9)


def test_first_order_lag_small_step():
    p = RobotParams(slip=0.0, max_accel=1e9)
    s = run([[10.0, 10.0]], p.motor_tau, params=p)
    assert np.allclose(s.wheels, 10.0 * (1 - np.exp(-1)), rtol=1e-6)


def test_straight_and_turn_match_kinematics():
    p = RobotParams(slip=0.0, max_accel=1e9, motor_tau=0.0)
    wl, wr = body_to_wheels(0.5, 1.0)
    s = run([[wl, wr]], 1.0, params=p, wheels=[wl, wr])
    expect = unicycle_step(np.zeros(3), 0.5, 1.0, 1.0)
    assert np.allclose(s.pose[0], expect, atol=1e-9)


def test_nan_command_means_stop():
    s = run([[np.nan, np.nan]], 0.5)
    assert np.all(s.wheels == 0) and np.allclose(s.pose, 0)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_slip_seeded_deterministic_and_dt_invariant_scale(seed):
    p = RobotParams(slip=0.03)
    a = run([[50.0, 50.0]], 0.2, params=p, seed=seed)
    b = run([[50.0, 50.0]], 0.2, params=p, seed=seed)
    assert np.array_equal(a.pose, b.pose)
    assert not np.allclose(a.pose, run([[50.0, 50.0]], 0.2, params=RobotParams(slip=0)).pose)


def test_slip_statistics_do_not_depend_on_dt():
    p = RobotParams(slip=0.03, max_accel=1e9, motor_tau=0.0)
    finals = {}
    for dt in (0.001, 0.005):
        rng = np.random.default_rng(3)
        s = initial_state(np.zeros((400, 3)))
        cmd = np.full((400, 2), 50.0)
        s.wheels[:] = 50.0
        for _ in range(int(round(1.0 / dt))):
            s = plant_step(s, cmd, dt, p, rng)
        finals[dt] = s.pose[:, 0].std()
    # std of the distance travelled after 1 s at 1 m/s: ~ 0.03*sqrt(0.001)/sqrt(2) = 0.67 mm
    assert 0.00045 < finals[0.001] < 0.001
    assert 0.6 < finals[0.001] / finals[0.005] < 1.6


def test_step_returns_new_object():
    s = initial_state(np.zeros((1, 3)))
    s2 = plant_step(s, np.array([[10.0, 10.0]]), 0.01, RobotParams(), np.random.default_rng(0))
    assert s2 is not s and np.all(s.wheels == 0)
