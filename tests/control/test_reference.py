"""Reference trajectory: within limits, continuous, ends at rest in the goal pose."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control import path_kernel
from soccer.control.reference import plan_reference, sample_many
from soccer.kernel.kinematics import wrap_angle

coord = st.floats(-2.0, 2.0)
ang = st.floats(-np.pi, np.pi)


@settings(max_examples=60, deadline=None)
@given(x0=coord, y0=coord, th0=ang, x1=coord, y1=coord, th1=ang,
       vmax=st.floats(0.2, 1.5), amax=st.floats(0.3, 3.0), t0=st.floats(-5, 5))
def test_reference_within_limits_and_ends_at_goal(x0, y0, th0, x1, y1, th1, vmax, amax, t0):
    start, goal = np.array([x0, y0, th0]), np.array([x1, y1, th1])
    tr = plan_reference(start, goal, t0, vmax, amax)
    ts = np.linspace(t0 - 0.5, tr.t_end + 0.5, 3001)
    pose, vel = tr.sample_array(ts)
    assert np.all(np.isfinite(pose)) and np.all(np.isfinite(vel))
    # starts at the start pose at rest, ends at the goal at rest
    assert np.allclose(pose[0], [x0, y0, wrap_angle(th0)], atol=1e-9)
    end = tr.sample(tr.t_end)
    assert np.allclose(end.pose[:2], goal[:2], atol=1e-9)
    assert abs(wrap_angle(end.pose[2] - th1)) < 1e-9 and end.v == 0 and end.omega == 0
    after = tr.sample(tr.t_end + 10.0)
    assert np.allclose(after.pose[:2], goal[:2]) and after.v == 0
    # limits: speed, tangential acceleration, wheel rim speed
    assert np.all(vel[:, 0] >= 0) and vel[:, 0].max() <= vmax + 1e-9
    dt = ts[1] - ts[0]
    acc = np.diff(vel[:, 0]) / dt
    assert np.all(np.abs(acc) <= amax * 1.02 + 1e-6)
    assert np.all(np.abs(vel[:, 0]) + 0.0325 * np.abs(vel[:, 1]) <= 2.0 + 1e-6)
    # position is continuous and consistent with the speed within 5% (no jumps)
    step = np.hypot(*np.diff(pose[:, :2], axis=0).T)
    jump = 1e-3 if tr.spin else 0.0  # a spin may also shift the position by < 1 mm
    assert np.all(step <= 1.05 * (0.5 * (vel[1:, 0] + vel[:-1, 0])) * dt + 1e-9 + jump)


def test_paper_scenario_heading_follows_tangent():
    tr = plan_reference([0, 0, 0], [2, 2, np.pi / 2], 0.0)
    assert 3.0 < tr.t_end < 8.0
    ts = np.linspace(0.01, tr.t_end - 0.01, 500)
    pose, vel = tr.sample_array(ts)
    d = np.diff(pose[:, :2], axis=0)
    tangent = np.arctan2(d[:, 1], d[:, 0])
    assert np.all(np.abs(wrap_angle(tangent - pose[:-1, 2])) < 0.05)
    # omega is the derivative of the heading
    dth = wrap_angle(np.diff(pose[:, 2])) / (ts[1] - ts[0])
    assert np.allclose(dth, 0.5 * (vel[1:, 1] + vel[:-1, 1]), atol=0.05)


def test_turn_on_the_spot_and_sample_many():
    tr = plan_reference([1, 1, 0], [1, 1, np.pi / 2], 2.0)
    mid = tr.sample(0.5 * (2.0 + tr.t_end))
    assert np.allclose(mid.pose[:2], [1, 1]) and mid.v == 0 and mid.omega > 0
    assert tr.spin
    poses, vel = sample_many([tr, None], tr.t_end + 1)
    assert np.allclose(poses[0], [1, 1, np.pi / 2]) and np.all(np.isnan(poses[1]))
    assert np.all(np.isnan(vel[1]))


def test_bad_input():
    with pytest.raises(ValueError):
        plan_reference([0, 0, np.nan], [1, 1, 0], 0.0)
    with pytest.raises(ValueError):
        plan_reference([0, 0, 0], [1, 1, 0], 0.0, max_speed=0.0)


@settings(max_examples=60, deadline=None)
@given(x1=st.floats(0.3, 2.5), y1=coord, th1=st.floats(-1.0, 1.0),
       v_start=st.floats(0.0, 2.0), vmax=st.floats(0.2, 1.5), amax=st.floats(0.3, 3.0))
def test_a_reference_from_a_moving_robot_starts_at_its_speed(x1, y1, th1, v_start, vmax, amax):
    """v_start (a replan of a moving robot): the reference starts at that speed where the
    limits and the stop at the goal allow it (never above them), and still ends at rest in
    the goal within the same limits."""
    goal = np.array([x1, y1, th1])
    tr = plan_reference(np.zeros(3), goal, 1.0, vmax, amax, v_start=v_start)
    rest = plan_reference(np.zeros(3), goal, 1.0, vmax, amax)
    ts = np.linspace(1.0, tr.t_end, 3001)
    pose, vel = tr.sample_array(ts)
    assert np.allclose(pose[0], 0.0, atol=1e-9)
    end = tr.sample(tr.t_end)
    assert np.allclose(end.pose[:2], goal[:2], atol=1e-9) and end.v == 0
    assert np.all(vel[:, 0] >= 0) and vel[:, 0].max() <= vmax + 1e-9
    acc = np.diff(vel[:, 0]) / (ts[1] - ts[0])
    assert np.all(np.abs(acc) <= amax * 1.02 + 1e-6)
    if not tr.spin and tr.then is None:  # one curve (not turn-drive-turn)
        assert vel[0, 0] <= v_start + 1e-9
        assert tr.t_end <= rest.t_end + 1e-9  # never slower than from rest
    else:
        assert vel[0, 0] == 0.0


def test_a_reference_from_a_moving_robot_keeps_its_speed_when_it_can():
    tr = plan_reference(np.zeros(3), np.array([2.0, 0.0, 0.0]), 0.0, 1.0, 1.0, v_start=0.6)
    assert tr.sample(0.0).v == pytest.approx(0.6)
    assert plan_reference(np.zeros(3), np.array([2.0, 0.0, 0.0]), 0.0, 1.0, 1.0).sample(0.0).v == 0
    # too fast to stop in 0.1 m at 1 m/s^2: it starts at what can still stop there
    tr = plan_reference(np.zeros(3), np.array([0.1, 0.0, 0.0]), 0.0, 1.0, 1.0, v_start=0.9)
    assert tr.sample(0.0).v <= np.sqrt(2 * 1.0 * 0.1) + 1e-6
    with pytest.raises(ValueError):
        plan_reference(np.zeros(3), np.zeros(3), 0.0, 1.0, 1.0, v_start=float("nan"))


@settings(max_examples=80, deadline=None)
@given(x0=coord, y0=coord, th0=ang, x1=coord, y1=coord, th1=ang, near=st.booleans(),
       vmax=st.floats(0.02, 1.5), v_start=st.floats(0.0, 1.0), turn_first=st.booleans(),
       t0=st.floats(-100, 100), seed=st.integers(0, 2**32 - 1))
def test_the_compiled_sampling_is_numpy_bit_for_bit(x0, y0, th0, x1, y1, th1, near, vmax,
                                                    v_start, turn_first, t0, seed):
    """`sample_array` (compiled driving segments, each time on its own segment) gives the
    bytes `sample_numpy` does: sorted and shuffled times, node times, NaN and infinities."""
    start = np.array([x0, y0, th0])
    goal = start + [1e-4, 0.0, th1] if near else np.array([x1, y1, th1])  # near: a spin
    tr = plan_reference(start, goal, t0, vmax, v_start=v_start, turn_first=turn_first)
    rng = np.random.default_rng(seed)
    ts = np.concatenate([
        np.linspace(t0 - 0.5, tr.t_end + 0.5, 501), t0 + tr.node_t,
        rng.uniform(t0 - 1.0, tr.t_end + 1.0, 50), [np.nan, np.inf, -np.inf, t0, tr.t_end]])
    rng.shuffle(ts)
    for got, want in zip(tr.sample_array(ts), tr.sample_numpy(ts), strict=True):
        nan = np.isnan(want)
        assert np.array_equal(np.isnan(got), nan)
        assert got[~nan].tobytes() == want[~nan].tobytes()


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(st.floats(-20.0, 20.0), st.sampled_from(
    [np.pi, -np.pi, 2 * np.pi, -2 * np.pi, 3 * np.pi, 0.0, -0.0, np.nan, np.inf])),
    min_size=0, max_size=60))
def test_the_compiled_unwrap_is_numpys(angles):
    """`path_kernel.unwrap` (RefBank's headings) gives numpy's `unwrap` bytes: steps of
    exactly pi either way, whole turns, signed zeros, NaN and infinities."""
    p = np.array(angles, dtype=float)
    with np.errstate(invalid="ignore"):  # numpy on inf - inf
        want = np.unwrap(p)
    got = path_kernel.unwrap(p)
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(got), nan)
    assert got[~nan].tobytes() == want[~nan].tobytes()
