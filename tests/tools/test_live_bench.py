"""The live bench's tracking-error arithmetic (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from soccer.tools.bench.live import summarise, tracking_errors


def test_reference_compared_with_truth_one_period_later() -> None:
    period = 0.02
    t = np.arange(0.0, 1.0, period)
    # the robot moves at 1 m/s along x; the reference for t + period is exactly there
    truth = np.column_stack(
        [np.arange(0.0, 1.2, 0.005), np.arange(0.0, 1.2, 0.005), 0 * np.arange(0.0, 1.2, 0.005)]
    )
    tel = np.column_stack([t, t + period, np.zeros_like(t)])
    times, err = tracking_errors(tel, truth, period)
    assert len(err) == len(t) and np.allclose(err, 0.0, atol=1e-9)
    assert np.allclose(times, t + period)
    # comparing at t instead would be off by one period of motion (2 cm)
    _, err0 = tracking_errors(tel, truth, 0.0)
    assert np.allclose(err0[1:], period, atol=1e-9)


def test_samples_outside_the_truth_span_are_dropped_and_summary() -> None:
    truth = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    tel = np.array([[0.5, 0.0, 0.3], [1.5, 0.0, 0.4], [2.5, 0.0, 0.0]])
    times, err = tracking_errors(tel, truth, 0.0)
    assert times.tolist() == [1.5] and np.allclose(err, [0.4])
    s = summarise(times, err)
    assert s["samples"] == 1 and abs(s["max_error_m"] - 0.4) < 1e-12
    assert summarise(np.zeros(0), np.zeros(0))["max_error_m"] is None
    assert tracking_errors(np.zeros((0, 3)), truth, 0.0)[1].size == 0


def test_vision_noise_and_prediction_error_split() -> None:
    from soccer.tools.bench.live import prediction_error, vision_noise

    rng = np.random.default_rng(3)
    t = np.arange(0.0, 10.0, 0.01)
    truth = np.column_stack([t, 0.5 * t, np.zeros_like(t), np.zeros_like(t)])  # +x at 0.5 m/s
    tc = np.arange(0.1, 9.9, 1 / 60)
    noise = rng.normal(0.0, [0.002, 0.002, 0.01], (len(tc), 3))
    poses = np.column_stack([tc, 0.5 * tc + noise[:, 0], noise[:, 1], 0.3 + noise[:, 2]])
    v = vision_noise(poses, truth)
    assert abs(v["vision_xy_std_m"] - 0.002) < 2e-4
    assert abs(v["vision_theta_mean_rad"] - 0.3) < 2e-3  # a heading bias shows as the mean
    assert abs(v["vision_theta_std_rad"] - 0.01) < 1e-3
    assert abs(v["vision_theta_autocorr_lag1"]) < 0.1  # white
    # predictions 1 cm ahead along the heading and 2 mm to its left, for t + T
    period = 1 / 60
    comp = np.column_stack([tc, 0.5 * (tc + period) + 0.01, np.full_like(tc, 0.002)])
    p = prediction_error(comp, truth, period)
    assert abs(p["prediction_bias_along_m"] - 0.01) < 1e-6
    assert abs(p["prediction_bias_across_m"] - 0.002) < 1e-6
    assert vision_noise(poses[:0], truth) == {} and prediction_error(comp[:0], truth, period) == {}


def test_offline_comparison_runs_at_the_noise_vision_measured() -> None:
    """bench live's offline side simulates the camera with the noise measured live (the
    same sensor on both sides); more noise there gives a larger offline error."""
    from soccer.tools.bench.live_offline import _measured_noise, offline

    rows = [{"per_run": [{"vision_xy_std_m": 0.002, "vision_theta_std_rad": 0.012},
                         {"vision_xy_std_m": 0.004, "vision_theta_std_rad": 0.014}]},
            {"per_run": [{"error": "timed out"}]}]
    assert _measured_noise(rows) == pytest.approx((0.003, 0.013))
    assert _measured_noise([{"per_run": [{}]}]) is None
    base = offline([150.0], "pfc-delay", seeds=3)[150.0]
    noisy = offline([150.0], "pfc-delay", seeds=3, noise=(0.006, 0.03))[150.0]
    assert noisy["tracking_rms_error_m"] > 1.5 * base["tracking_rms_error_m"], (base, noisy)


def test_tracking_bias_splits_along_and_across_the_heading() -> None:
    from soccer.tools.bench.live import tracking_bias, vision_noise

    ts = np.arange(0.0, 2.0, 0.01)
    heading = np.pi / 2  # moving along +y at 0.5 m/s
    truth = np.column_stack([ts, np.zeros_like(ts), 0.5 * ts, np.full_like(ts, heading)])
    period = 0.02
    t = np.arange(0.0, 1.5, period)
    # the reference 1 mm ahead of the robot and 0.5 mm to its left (the -x side)
    tel = np.column_stack([t, np.full_like(t, -0.0005), 0.5 * (t + period) + 0.001])
    b = tracking_bias(tel, truth, period)
    assert abs(b["tracking_along_mean_m"] - 0.001) < 1e-9
    assert abs(b["tracking_across_mean_m"] - 0.0005) < 1e-9
    assert b["tracking_along_std_m"] < 1e-9 and b["tracking_across_std_m"] < 1e-9
    early = tracking_bias(tel, truth, period, t_until=0.5)
    assert abs(early["tracking_along_mean_m"] - 0.001) < 1e-9
    assert tracking_bias(tel, truth, period, t_until=-1.0) == {}
    # vision seeing the robot 0.3 mm to its left (-x when heading +y): the same split
    poses = np.column_stack([ts, np.full_like(ts, -0.0003), 0.5 * ts, np.full_like(ts, heading)])
    v = vision_noise(poses, truth)
    assert abs(v["vision_bias_left_m"] - 0.0003) < 1e-9
    assert abs(v["vision_bias_x_m"] + 0.0003) < 1e-9
    assert abs(v["vision_bias_forward_m"]) < 1e-9 and abs(v["vision_bias_y_m"]) < 1e-9
