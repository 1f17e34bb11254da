"""Wire <-> domain round trips (soccer/kernel/convert.py), property-tested."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from soccer.kernel import convert
from soccer.kernel.kinematics import interpolate_poses, wrap_angle
from soccer.kernel.messages import Pose2D, Truth, decode, encode

coord = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
row = st.tuples(coord, coord, angle)
anything = st.floats(allow_nan=True, allow_infinity=True)


@given(row)
def test_pose_row_and_pose2d_are_inverse(r: tuple[float, float, float]) -> None:
    p = convert.pose2d(r)
    assert p is not None and convert.pose_row(p) == r
    assert convert.pose2d(convert.pose_row(p)) == p
    assert convert.pose_list(p) == list(r)
    # and over the wire too
    assert convert.pose_row(decode(Pose2D, encode(p))) == r


@given(st.tuples(anything, anything, anything))
def test_a_row_that_is_not_finite_is_no_pose(r: tuple[float, float, float]) -> None:
    p = convert.pose2d(r)
    assert (p is None) == (not all(math.isfinite(v) for v in r))
    if p is None:
        assert all(math.isnan(v) for v in convert.pose_row(p))
        assert convert.pose_list(p) is None


@given(anything)
def test_optional_numbers_round_trip(x: float) -> None:
    o = convert.finite_or_none(x)
    if math.isfinite(x):
        assert o == x and convert.none_as_nan(o) == x
    else:
        assert o is None and math.isnan(convert.none_as_nan(o))


@st.composite
def robots(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = draw(st.integers(min_value=0, max_value=8))
    ids = np.array(draw(st.lists(st.integers(0, 31), min_size=n, max_size=n, unique=True)),
                   dtype=np.int64)
    poses = np.array(draw(st.lists(row, min_size=n, max_size=n)), dtype=float).reshape(n, 3)
    conf = draw(arrays(float, n, elements=st.floats(0.0, 1.0)))
    speed = draw(arrays(float, n, elements=st.floats(-3.0, 3.0)))
    return ids, poses, conf, speed


@given(robots(), st.floats(0.0, 1.0))
def test_pose_messages_and_arrays_are_inverse(r, min_conf: float) -> None:  # noqa: ANN001
    ids, poses, conf, _ = r
    msgs = convert.pose_messages(ids, poses, conf, t_capture=10.0, t_sent=10.2, camera=1,
                                 frame=7, min_confidence=min_conf)
    keep = conf >= min_conf
    got_ids, got_poses, got_conf = convert.pose_arrays(msgs)
    assert np.array_equal(got_ids, ids[keep])
    assert np.array_equal(got_poses, poses[keep])
    assert np.array_equal(got_conf, conf[keep])
    assert all((m.t_capture, m.t_sent, m.camera, m.frame) == (10.0, 10.2, 1, 7) for m in msgs)


@given(robots(), st.one_of(st.none(), st.tuples(coord, coord)))
def test_truth_message_and_arrays_are_inverse(r, ball) -> None:  # noqa: ANN001
    ids, poses, _, speed = r
    msg = convert.truth_message(123.5, ids, poses, speed, -speed, ball)
    back = decode(Truth, encode(msg))  # through the wire form
    got_ids, got_poses, v, w, got_ball = convert.truth_arrays(back)
    assert np.array_equal(got_ids, ids) and np.array_equal(got_poses, poses)
    assert np.array_equal(v, speed) and np.array_equal(w, -speed)
    assert (got_ball is None) == (ball is None)
    if ball is not None:
        assert tuple(got_ball) == ball
    assert convert.truth_poses(back) == {
        int(i): tuple(p) for i, p in zip(ids, poses.tolist(), strict=True)
    }


@given(row, row, st.floats(0.0, 1.0))
def test_interpolated_poses_take_the_shorter_arc(p0, p1, a: float) -> None:  # noqa: ANN001
    p = interpolate_poses(np.array([p0]), np.array([p1]), np.array([a]))[0]
    assert np.allclose(p[:2], np.array(p0[:2]) + a * (np.array(p1[:2]) - np.array(p0[:2])))
    assert -math.pi < p[2] <= math.pi
    arc = float(wrap_angle(p1[2] - p0[2]))
    assert abs(float(wrap_angle(p[2] - p0[2]))) <= abs(arc) + 1e-9
    if a == 0.0:
        assert math.isclose(float(wrap_angle(p[2] - p0[2])), 0.0, abs_tol=1e-9)


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_angle_is_exact_inside_its_range_and_lands_in_it(a: float) -> None:
    w = float(wrap_angle(a))
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-6)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-6)
    if -math.pi < a <= math.pi:
        assert w == a  # a goal's 0.3 rad stays 0.3 (tests/web/test_service.py)
    assert float(wrap_angle(-math.pi)) == math.pi


@given(arrays(np.float64, st.tuples(st.integers(0, 4), st.integers(0, 5), st.just(2)),
              elements=st.sampled_from([0.5, -1.25, 3.0, math.nan, math.inf])))
def test_finite_paths_keep_each_rows_finite_points_in_order(pts: np.ndarray) -> None:
    want = []
    for row in pts:
        ok = np.isfinite(row).all(axis=1)
        want.append(row[ok].tolist() if ok.any() else None)
    assert convert.finite_paths(pts) == want
