"""The live bench's tracking-error arithmetic (pure)."""

from __future__ import annotations

import numpy as np

from host.live_bench import summarise, tracking_errors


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
