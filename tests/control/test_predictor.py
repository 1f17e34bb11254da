"""Predictor: eq. (9)/(10) as stated, and the delay-aware rollout against the plant."""

from __future__ import annotations

import numpy as np
import pytest

from soccer.control.predictor import CommandHistory, compensate, predict, rollout
from soccer.kernel.kinematics import unicycle_step
from soccer.kernel.robot import RobotParams, initial_state, plant_step


def test_predict_is_eq9_and_compensate_is_eq10():
    y = np.array([[0.1, 0.2, 3.0]])
    ym = predict(y, np.array([1.0]), np.array([2.0]), 0.05)
    assert np.allclose(ym, unicycle_step(y, 1.0, 2.0, 0.05))
    yc = compensate(ym, y, np.array([[0.1, 0.1, -3.1]]))
    assert np.allclose(yc[0, :2], ym[0, :2] + [0.0, 0.1])
    # theta difference wrapped: 3.0 - (-3.1) = 6.1 -> 6.1 - 2 pi
    assert np.isclose(yc[0, 2], (ym[0, 2] + 6.1 - 2 * np.pi + np.pi) % (2 * np.pi) - np.pi)


def test_rollout_recovers_the_pose_after_a_delay():
    """No noise: rolling a 0.8 s old measurement forward through the sent commands."""
    p = RobotParams(slip=0.0)
    T, dt, delay = 1 / 60, 1 / 960, 0.8
    rng = np.random.default_rng(0)
    hist = CommandHistory(3, int(1.2 / T) + 4, p)
    state = initial_state(np.zeros((3, 3)))
    log_t, log_pose = [], []
    cmds = rng.uniform(20, 90, (200, 3, 2))
    for k in range(120):
        t = k * T
        log_t.append(t)
        log_pose.append(state.pose.copy())
        hist.record(t, cmds[k // 10])
        for _ in range(16):
            state = plant_step(state, cmds[k // 10], dt, p, rng)
    t_now = 120 * T
    i = int(round((t_now - delay) / T))
    est = rollout(hist, log_pose[i], np.full(3, log_t[i]), t_now)
    err = np.hypot(*(est[:, :2] - state.pose[:, :2]).T)
    naive = np.hypot(*(log_pose[i][:, :2] - state.pose[:, :2]).T)
    assert np.all(err < 0.01) and np.all(naive > 0.1)
    assert np.all(np.abs(np.angle(np.exp(1j * (est[:, 2] - state.pose[:, 2])))) < 0.02)


def test_rollout_reset_rows_and_no_history():
    p = RobotParams()
    hist = CommandHistory(2, 10, p)
    pose = np.array([[1.0, 2.0, 0.3], [0.0, 0.0, 0.0]])
    assert np.allclose(rollout(hist, pose, np.zeros(2), 1.0), pose)
    for k in range(5):
        hist.record(k * 0.1, np.array([[50.0, 50.0], [50.0, 50.0]]))
    hist.reset(np.array([True, False]))
    out = rollout(hist, pose, np.zeros(2), 0.5)
    assert np.allclose(out[0], pose[0]) and out[1, 0] > 0.3
    # the ring is bounded: old commands fall out
    for k in range(5, 40):
        hist.record(k * 0.1, np.array([[50.0, 50.0], [50.0, 50.0]]))
    t, _, _ = hist.ordered()
    assert t.shape == (2, 10) and np.nanmin(t[1]) == 3.0


def test_filtered_predictor_gain_one_is_rollout_and_gain_half_averages_noise():
    from soccer.control.predictor import DelayAwarePredictor

    p = RobotParams(slip=0.0)
    T = 1 / 60
    rng = np.random.default_rng(2)
    errs = {}
    for gain in (1.0, 0.5):
        hist = CommandHistory(200, 100, p)
        est = DelayAwarePredictor(hist, gain=gain)
        state = initial_state(np.zeros((200, 3)))
        poses = []
        e = []
        for k in range(90):
            t = k * T
            poses.append(state.pose.copy())
            i = max(0, k - 18)  # 0.3 s old measurement with noise
            meas = poses[i] + rng.normal(0, [0.003, 0.003, 0.02], (200, 3))
            ok = np.ones(200, dtype=bool)
            y = est.predict(meas, np.full(200, i * T), t, ok)
            if gain == 1.0:
                assert np.allclose(y, rollout(hist, meas, np.full(200, i * T), t))
            e.append(np.hypot(*(y[:, :2] - state.pose[:, :2]).T))
            cmd = np.tile([40.0, 44.0], (200, 1))
            hist.record(t, cmd)
            for _ in range(8):
                state = plant_step(state, cmd, T / 8, p, rng)
        errs[gain] = np.mean(e[40:])
    assert errs[0.5] < 0.8 * errs[1.0]


def test_model_substeps_follow_a_chattering_command():
    """Commands that flip every period: one trapezoid per period misjudges the lagged wheel
    response and the rollout drifts; sub-steps at the plant's step follow it."""
    p = RobotParams(slip=0.0)
    T = 1 / 60
    errs = {}
    for sub in (1, 8):
        hist = CommandHistory(1, 80, p, substeps=sub)
        state = initial_state(np.zeros((1, 3)))
        for k in range(60):
            cmd = np.array([[30.0, 50.0]]) if k % 2 else np.array([[50.0, 20.0]])
            hist.record(k * T, cmd)
            for _ in range(8):
                state = plant_step(state, cmd, T / 8, p, np.random.default_rng(0))
        est = rollout(hist, np.zeros((1, 3)), np.zeros(1), 60 * T)
        errs[sub] = float(np.hypot(*(est[0, :2] - state.pose[0, :2])))
    assert errs[8] < 1e-6 < errs[1]
    with pytest.raises(ValueError):
        CommandHistory(1, 10, p, substeps=0)


def test_a_command_older_than_the_hold_time_stops_the_model():
    """A stall of the control host: the radio resends the last command for its stale time,
    then STOP; the rollout after the stall must find the robot where it stopped, not
    rolled on under the last command (noise-free plant playing that robot end)."""
    p = RobotParams(slip=0.0)
    T, dt, hold = 1 / 60, 1 / 960, 0.2
    rng = np.random.default_rng(1)
    state = initial_state(np.zeros((2, 3)))
    hists = [CommandHistory(2, 200, p) for _ in range(2)]  # with / without `expire`
    cmd = np.array([[40.0, 44.0], [30.0, 30.0]])
    log: dict[int, np.ndarray] = {}
    for k in range(60):  # 1 s of driving, a command every period
        log[k] = state.pose.copy()
        for h in hists:
            h.record(k * T, cmd)
        for _ in range(16):
            state = plant_step(state, cmd, dt, p, rng)
    t_last = 59 * T
    t = t_last + dt * 16
    while t < t_last + 0.6:  # stalled: the robot ends the command at t_last + hold
        wheels = cmd if t < t_last + hold else np.zeros((2, 2))
        state = plant_step(state, wheels, dt, p, rng)
        t += dt
    assert hists[0].expire(t, hold, T) and not hists[0].expire(t, hold, T)  # once
    assert not hists[1].expire(t, 0.0, T)
    assert not CommandHistory(2, 10, p).expire(1.0, hold, T)  # nothing recorded yet
    seen_k = 50  # the camera's newest pose is from before the stall
    est, old = (rollout(h, log[seen_k], np.full(2, seen_k * T), t) for h in hists)
    err_new = np.hypot(*(est[:, :2] - state.pose[:, :2]).T)
    err_old = np.hypot(*(old[:, :2] - state.pose[:, :2]).T)
    assert err_new.max() < 0.01, err_new
    assert err_old.min() > 0.05, err_old  # rolled on at ~0.2-0.3 m/s for ~0.4 s
