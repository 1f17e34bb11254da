"""Kinematics: eq. (9) against fine numerical integration, wheel <-> body, wrapping."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.kernel.kinematics import (
    body_to_wheels,
    pose_error,
    unicycle_step,
    wheels_to_body,
    wrap_angle,
)

finite = st.floats(-50.0, 50.0, allow_nan=False)
angles = st.floats(-40.0, 40.0, allow_nan=False)


def rk4(pose: np.ndarray, v: float, w: float, dt: float, n: int) -> np.ndarray:
    def f(p: np.ndarray) -> np.ndarray:
        return np.array([v * np.cos(p[2]), v * np.sin(p[2]), w])

    p = pose.astype(float).copy()
    h = dt / n
    for _ in range(n):
        k1 = f(p)
        k2 = f(p + 0.5 * h * k1)
        k3 = f(p + 0.5 * h * k2)
        k4 = f(p + h * k3)
        p = p + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return p


@settings(max_examples=150, deadline=None)
@given(
    x=st.floats(-3, 3), y=st.floats(-3, 3), th=st.floats(-np.pi, np.pi),
    v=st.floats(-2, 2), w=st.one_of(st.floats(-7, 7), st.floats(-1e-9, 1e-9), st.just(0.0)),
    dt=st.floats(1e-4, 1.0),
)
def test_eq9_matches_fine_integration(x, y, th, v, w, dt):
    pose = np.array([x, y, th])
    got = unicycle_step(pose, v, w, dt)
    ref = rk4(pose, v, w, dt, 400)
    assert np.allclose(got[:2], ref[:2], atol=1e-9)
    assert abs(wrap_angle(got[2] - ref[2])) < 1e-9
    assert -np.pi < got[2] <= np.pi


def test_eq9_paper_form_and_zero_limit():
    # the paper's literal form (v/omega)(sin th1 - sin th0) for a generic omega
    pose = np.array([[0.3, -0.2, 0.7]])
    v, w, dt = 1.2, 2.5, 0.1
    th1 = 0.7 + w * dt
    got = unicycle_step(pose, np.array([v]), np.array([w]), dt)[0]
    assert np.isclose(got[0], 0.3 + v / w * (np.sin(th1) - np.sin(0.7)))
    assert np.isclose(got[1], -0.2 + v / w * (np.cos(0.7) - np.cos(th1)))
    # omega -> 0: straight line, and continuity from both sides
    straight = unicycle_step(pose, np.array([v]), np.array([0.0]), dt)[0]
    assert np.allclose(straight, [0.3 + v * dt * np.cos(0.7), -0.2 + v * dt * np.sin(0.7), 0.7])
    near = unicycle_step(pose, np.array([v]), np.array([1e-12]), dt)[0]
    assert np.allclose(near, straight, atol=1e-12)


def test_unicycle_vectorised_rows_independent():
    rng = np.random.default_rng(1)
    poses = rng.uniform(-1, 1, (50, 3))
    v = rng.uniform(-2, 2, 50)
    w = rng.uniform(-6, 6, 50)
    batch = unicycle_step(poses, v, w, 0.05)
    for i in range(50):
        assert np.allclose(batch[i], unicycle_step(poses[i], v[i], w[i], 0.05))


@settings(max_examples=200, deadline=None)
@given(v=finite, w=finite, r=st.floats(0.005, 0.1), L=st.floats(0.02, 0.5))
def test_wheel_body_round_trip(v, w, r, L):
    wl, wr = body_to_wheels(v, w, r, L)
    v2, w2 = wheels_to_body(wl, wr, r, L)
    assert np.isclose(v2, v, atol=1e-9, rtol=1e-9)
    assert np.isclose(w2, w, atol=1e-9, rtol=1e-9)
    # eq. (1)-(2): rim speeds
    assert np.isclose((r * wr - r * wl) / L, w, atol=1e-9, rtol=1e-9)


def test_wheel_signs():
    wl, wr = body_to_wheels(np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    assert np.allclose(wl, [50.0, -1.625]) and np.allclose(wr, [50.0, 1.625])


@settings(max_examples=300, deadline=None)
@given(a=angles)
def test_wrap_angle(a):
    w = float(wrap_angle(a))
    assert -np.pi < w <= np.pi
    k = (a - w) / (2 * np.pi)
    assert abs(k - round(k)) < 1e-9


def test_wrap_angle_edges():
    got = wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0, 2 * np.pi]))
    assert np.allclose(got, [np.pi, np.pi, np.pi, np.pi, 0.0, 0.0])
    assert np.all(got > -np.pi)


def test_pose_error_ed():
    e = pose_error(np.array([[1.0, 1.0, 0.5]]), np.array([[0.0, 0.0, np.pi / 2]]))[0]
    assert np.allclose(e, [1.0, 1.0, 0.5 - np.pi / 2, 1.0])
