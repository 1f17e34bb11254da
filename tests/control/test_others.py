"""Other robots for avoidance: velocity from recent frames, extrapolation to now."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control.others import OtherRobots, OthersParams


@settings(max_examples=40, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(0.0, 2.0), st.integers(0, 10**6))
def test_linear_motion_is_extrapolated_to_now(vx: float, vy: float, delay: float,
                                              seed: int) -> None:
    rng = np.random.default_rng(seed)
    o = OtherRobots(exclude={0})
    ts = np.arange(30) / 60.0
    for t in ts:
        x, y = 0.5 + vx * t, 1.0 + vy * t
        o.add(5, x + rng.normal(0, 0.002), y + rng.normal(0, 0.002), float(t))
    now = float(ts[-1] + delay)
    ids, xy, vel = o.now(now)
    assert list(ids) == [5]
    assert np.allclose(vel[0], [vx, vy], atol=0.15)
    expect = np.array([0.5 + vx * now, 1.0 + vy * now])
    assert np.hypot(*(xy[0] - expect)) <= 0.15 * max(delay, 0.1) + 0.01


def test_ours_stale_repeated_and_out_of_order_poses() -> None:
    o = OtherRobots(exclude={1}, params=OthersParams(max_age_s=1.0))
    o.add(1, 0.0, 0.0, 1.0)  # ours: ignored
    o.add(2, 1.0, 1.0, 1.0)
    o.add(2, 9.0, 9.0, 0.5)  # older than the newest: ignored
    o.add(2, 9.0, 9.0, 1.0)  # repeated: ignored
    ids, xy, vel = o.now(1.5)
    assert list(ids) == [2] and np.allclose(xy[0], [1.0, 1.0]) and np.allclose(vel, 0.0)
    assert o.now(2.5)[0].size == 0  # not seen for over max_age_s
    o.add(40, 0.0, 0.0, 1.0)  # not a robot id: ignored
    assert o.now(1.2)[0].tolist() == [2]
