"""The pure core of the web service: ring buffer, angle wrap, loopback check, summaries."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from soccer.kernel.kinematics import wrap_angle
from soccer.web.state import (
    HISTORY_COLUMNS,
    History,
    WebState,
    is_loopback,
    telemetry_row,
)
from tests.web.helpers import telemetry


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-6)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-6)


@given(st.integers(min_value=1, max_value=50), st.integers(min_value=0, max_value=200))
def test_history_keeps_the_newest_rows_in_order(capacity, n):
    h = History(capacity)
    for k in range(n):
        h.append(np.full(len(HISTORY_COLUMNS), float(k)))
    rows = h.ordered()
    assert len(h) == min(n, capacity) == len(rows)
    assert list(rows[:, 0]) == [float(k) for k in range(max(0, n - capacity), n)]


def test_history_memory_is_bounded():
    s = WebState(n_robots=2, history_s=1.0, max_rate_hz=10.0)  # 10 rows per robot
    for k in range(100):
        s.on_telemetry(telemetry(0, t=1000.0 + k * 0.01), mono=0.0)
    cols = s.history(0, 1e9, now=2000.0)
    assert len(cols["t"]) == 10 and cols["t"][-1] == 1000.99


def test_telemetry_row_maps_none_to_nan():
    row = telemetry_row(telemetry(1, reference=None, error=None, delay=None))
    named = dict(zip(HISTORY_COLUMNS, row, strict=True))
    assert math.isnan(named["ref_x"]) and math.isnan(named["e_d"]) and math.isnan(named["delay"])
    assert named["x"] == 0.5 and named["state"] == 1.0  # "tracking"


def test_known_robots():
    s = WebState(n_robots=3)
    assert [s.known(i) for i in (-1, 0, 2, 3, 31, 32)] == [False, True, True, False, False, False]
    s.on_telemetry(telemetry(31), mono=0.0)
    assert s.known(31) and s.known_ids() == [0, 1, 2, 31]


def test_changed_since_only_returns_updated_robots():
    s = WebState()
    s.on_telemetry(telemetry(0), 0.0)
    v, out = s.changed_since(0)
    s.on_telemetry(telemetry(4), 0.0)
    v2, out2 = s.changed_since(v)
    assert [r["id"] for r in out] == [0] and [r["id"] for r in out2] == [4] and v2 > v
    assert s.changed_since(v2) == (v2, [])
    assert s.changed_since(0, {4})[1][0]["id"] == 4


def test_loopback_hosts():
    assert all(is_loopback(h) for h in ["127.0.0.1", "127.3.2.1", "localhost", "::1", "[::1]"])
    assert not any(is_loopback(h) for h in ["0.0.0.0", "192.168.1.5", "::", "example.com", ""])


def test_web_settings_accept_controls_id_spec_for_robots(monkeypatch):
    from soccer.web.service import WebSettings

    monkeypatch.setenv("SOCCER_ROBOTS", "0-10")
    assert WebSettings().robots == 11
    monkeypatch.setenv("SOCCER_ROBOTS", "5")
    assert WebSettings().robots == 5
