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


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10**6), st.floats(0.0, 0.8))
def test_unidentified_robots_are_tracked_without_ids_and_extrapolated(seed: int,
                                                                       delay: float) -> None:
    """Issue 12 item 4: robots vision saw without an id, in any order per frame, become
    tracks whose motion is extrapolated like any other robot's."""
    from soccer.control.others import UnidentifiedTracks

    rng = np.random.default_rng(seed)
    start = np.array([[0.5, 0.5], [1.5, 1.2], [1.0, 2.0]])
    vel = np.array([[0.6, 0.0], [0.0, -0.5], [0.0, 0.0]])
    u = UnidentifiedTracks()
    ts = np.arange(20) / 60.0
    for t in ts:
        pts = start + vel * t + rng.normal(0, 0.002, start.shape)
        u.add_frame(float(t), pts[rng.permutation(3)])
    now = float(ts[-1] + delay)
    xy, v, span = u.now(now)
    assert xy.shape == (3, 2) and np.allclose(span, delay, atol=1e-6)
    for k in range(3):
        j = int(np.argmin(np.hypot(*(xy - (start[k] + vel[k] * now)).T)))
        assert np.allclose(v[j], vel[k], atol=0.15)
        assert np.hypot(*(xy[j] - (start[k] + vel[k] * now))) <= 0.15 * max(delay, 0.1) + 0.01
    assert u.now(ts[-1] + 3.1)[0].shape[0] == 0  # not seen for over OthersParams.max_age_s


def test_an_unidentified_robot_on_the_path_is_avoided() -> None:
    """The loop's carrot keeps the margin from a robot known only from vision's
    unidentified detections (OthersInbox -> ControlLoop.tick's others)."""
    from soccer.control.avoid import AvoidParams
    from soccer.control.inbox import OthersInbox
    from soccer.control.loop import ControlLoop, LoopParams
    from soccer.kernel.field import ROBOT_RADIUS_M

    T = 1 / 60
    inbox = OthersInbox({0})
    loop = ControlLoop([0], LoopParams(avoid=AvoidParams()))
    loop.set_goal(0, (2.0, 1.0, 0.0))
    pose = np.array([[0.0, 1.0, 0.0]])
    closest = np.inf
    for k in range(int(6 / T)):
        t = 100.0 + k * T
        inbox.add_unidentified(t - 0.15, np.array([[1.0, 1.0]]))  # standing on the path
        ids, oxy, ovel, span = inbox.now(t)
        assert ids.tolist() == [-1]
        res = loop.tick(t, pose, np.array([t - 0.15]), False, oxy, ovel, span, ids)
        if np.isfinite(res.reference[0]).all():
            pose = res.reference.copy()  # perfect tracking: the robot is its carrot
        closest = min(closest, float(np.hypot(*(pose[0, :2] - [1.0, 1.0]))))
    assert closest >= 2 * ROBOT_RADIUS_M + 0.5 * AvoidParams().other_margin_m, closest
    assert pose[0, 0] > 1.5  # and it got past


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_now_is_the_statement_over_the_whole_window(seed: int) -> None:
    """`OtherRobots.now` keeps each id's newest capture time as poses arrive; the same as
    the maximum over its window of finite capture times (the statement it replaced),
    through out-of-order, repeated, non-finite poses and forgotten ids."""
    rng = np.random.default_rng(seed)
    board = OtherRobots()
    t = 100.0
    for _ in range(200):
        rid = int(rng.integers(0, 6))
        if rng.random() < 0.05:
            board.forget(rid)
            continue
        tc = t + rng.uniform(-0.05, 0.02)
        tc = [tc, np.nan, np.inf][int(rng.choice(3, p=[0.96, 0.02, 0.02]))]
        board.add(rid, *rng.uniform(-2, 2, 2), tc)
        t += rng.uniform(0.0, 0.05)
        q = t + rng.uniform(0.0, 4.0)
        ids, xy, vel = board.now(q)
        latest = np.nanmax(np.where(np.isfinite(board._t), board._t, -np.inf), axis=1)
        want = np.flatnonzero(np.isfinite(latest) & (q - latest <= board.p.max_age_s))
        np.testing.assert_array_equal(ids, want)
        np.testing.assert_array_equal(board.span,
                                      np.clip(q - latest[want], 0.0, board.p.max_extrapolate_s))
        assert xy.shape == vel.shape == (want.size, 2)
