"""The control inbox, pure: decoded messages and explicit times in, board state out."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control.inbox import IN_VIEW_S, EstopFlag, GoalInbox, PoseBoard
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import DetectedRobot, DetectionFrame, Estop, Goal, Pose


def _pose(rid: int, tc: float, x: float = 0.0, camera: int = 0) -> Pose:
    return Pose(robot_id=rid, x=x, y=1.0, theta=0.5, t_capture=tc, t_sent=tc + 0.01,
                camera=camera, frame=int(tc * 60), confidence=1.0)


def _frame(rids: list[int], tc: float, camera: int = 0, x: float = 0.0) -> DetectionFrame:
    return DetectionFrame(
        camera=camera, frame=int(tc * 60), t_capture=tc, t_sent=tc + 0.01,
        robots=[DetectedRobot(robot_id=r, x=x + r, y=1.0, theta=0.5, confidence=1.0)
                for r in rids],
    )


def test_a_frame_fills_our_robots_and_ignores_the_others() -> None:
    b = PoseBoard([2, 5])
    assert b.on_frame(_frame([1, 2, 5, 9], 10.0), now=100.0) is False  # nobody expected yet
    pose, tc, arrival = b.snapshot(100.001)
    assert pose.tolist() == [[2.0, 1.0, 0.5], [5.0, 1.0, 0.5]]
    assert tc.tolist() == [10.0, 10.0] and arrival.tolist() == [100.0, 100.0]
    assert b.received == 2 and b.frames == 1 and b.rejected == 0


def test_frame_completes_at_once_and_a_missed_detection_does_not_hold_it() -> None:
    b = PoseBoard([0, 1, 2])
    b.on_frame(_frame([0, 1, 2], 1.0), now=10.0)
    b.snapshot(10.005)  # all three in view now
    assert b.on_frame(_frame([0, 1, 2], 1.1), now=10.1) is True
    b.snapshot(10.105)
    # robot 2 missing from this camera's frame: the frame is still complete
    assert b.on_frame(_frame([0, 1], 1.2), now=10.2) is True
    # a frame already complete (same t_capture again) does not trigger twice
    assert b.on_frame(_frame([0, 1], 1.2), now=10.21) is False


def test_another_cameras_robot_holds_the_frame_for_the_grid() -> None:
    b = PoseBoard([0, 1])
    b.on_frame(_frame([0], 1.0, camera=0), now=10.0)
    b.on_frame(_frame([1], 1.005, camera=1), now=10.001)
    b.snapshot(10.01)
    # camera 0's next frame lacks robot 1, which camera 1 sees: not complete
    assert b.on_frame(_frame([0], 1.0167, camera=0), now=10.017) is False


def test_per_robot_poses_complete_when_every_robot_in_view_has_the_frame() -> None:
    b = PoseBoard([0, 1])
    for r in (0, 1):
        b.on_pose(r, _pose(r, 1.0), now=10.0)
    b.snapshot(10.01)
    assert b.on_pose(0, _pose(0, 1.1), now=10.1) is False
    assert b.on_pose(1, _pose(1, 1.1), now=10.1) is True


def test_robots_out_of_view_do_not_hold_a_frame() -> None:
    b = PoseBoard([0, 1])
    b.on_pose(1, _pose(1, 1.0), now=10.0)
    b.on_pose(0, _pose(0, 1.0), now=10.0 + IN_VIEW_S)
    b.snapshot(10.0 + IN_VIEW_S + 0.01)  # robot 1 was last seen too long ago
    assert b.on_pose(0, _pose(0, 1.5), now=10.3) is True


def test_old_and_foreign_poses_are_dropped_and_counted() -> None:
    b = PoseBoard([3])
    b.on_pose(3, _pose(3, 2.0, x=1.0), now=1.0)
    b.on_pose(3, _pose(3, 1.0, x=9.0), now=1.1)  # older t_capture: out of order
    b.on_frame(_frame([3], 1.5, x=7.0), now=1.2)  # an older frame too
    assert b.on_pose(3, _pose(4, 3.0, x=5.0), now=1.3) is False  # robot 4 on 3's key
    b.on_pose(7, _pose(7, 3.0), now=1.3)  # not our robot
    b.reject("bad payload")
    pose, tc, _ = b.snapshot(1.4)
    assert pose[0, 0] == 1.0 and tc[0] == 2.0
    assert b.out_of_order == 2 and b.rejected == 3


def test_a_robot_twice_in_a_frame_keeps_the_later_row_and_others_are_counted() -> None:
    b = PoseBoard([0, 1])
    f = codec(DetectionFrame).struct(
        camera=2, frame=1, t_capture=3.0, t_sent=3.01, robots=[
            codec(DetectedRobot).struct(robot_id=r, x=x, y=0.0, theta=0.0, confidence=1.0)
            for r, x in ((1, 5.0), (7, 0.0), (1, 6.0), (31, 0.0))])
    assert b.store_frame(f, now=1.0) == (False, 2)  # robots 7 and 31 are another's
    pose, tc, _ = b.snapshot(1.01)
    assert pose[1, 0] == 6.0 and tc.tolist()[1] == 3.0 and np.isnan(tc[0])
    assert b.received == 2 and b.camera.tolist() == [-1, 2]


def test_the_board_takes_the_generated_structs_too() -> None:
    b = PoseBoard([0])
    f = codec(DetectionFrame).decode(codec(DetectionFrame).encode(_frame([0], 4.0)))
    b.on_frame(f, now=1.0)
    p = codec(Pose).decode(codec(Pose).encode(_pose(0, 5.0, x=3.0)))
    b.on_pose(0, p, now=1.1)
    pose, tc, _ = b.snapshot(1.2)
    assert pose[0].tolist() == [3.0, 1.0, 0.5] and tc[0] == 5.0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(0, 100)), min_size=1, max_size=40))
def test_the_board_keeps_the_newest_pose_per_robot(seq: list[tuple[int, float]]) -> None:
    b = PoseBoard(list(range(6)))
    for k, (rid, tc) in enumerate(seq):
        if k % 2:
            b.on_pose(rid, _pose(rid, tc, x=tc), now=float(k))
        else:
            b.on_frame(_frame([rid], tc, x=tc - rid), now=float(k))
    _, t_capture, _ = b.snapshot(1e3)
    for rid in range(6):
        tcs = [tc for r, tc in seq if r == rid]
        if tcs:
            assert t_capture[rid] == max(tcs)
        else:
            assert np.isnan(t_capture[rid])


def _goal(rid: int, x: float = 1.0) -> Goal:
    return Goal(robot_id=rid, x=x, y=0.0, theta=0.0)


def test_goals_live_wins_over_fetched_and_delete_clears() -> None:
    g = GoalInbox()
    g.on_goal(1, _goal(1, x=5.0))
    g.offer_fetched({1: _goal(1, x=0.5), 2: _goal(2)})  # late-join answers
    out = g.drain()
    assert out[1] is not None and out[1].x == 5.0 and out[2] == _goal(2)
    g.on_goal(2, None)
    assert g.drain() == {2: None}
    assert g.drain() == {}
    g.on_goal(3, _goal(4))  # robot 4's goal on robot 3's key
    assert g.drain() == {} and g.rejected == 1


def test_goals_drain_at_most_limit_new_goals_in_order_and_every_clear() -> None:
    g = GoalInbox()
    for rid in (5, 1, 7, 3):
        g.on_goal(rid, _goal(rid))
    g.on_goal(9, None)
    g.on_goal(1, _goal(1, x=2.0))  # a newer goal for 1 keeps 1's place
    first = g.drain(limit=2)
    assert list(first) == [5, 1, 9] and first[1] is not None and first[1].x == 2.0
    g.on_goal(3, None)  # cleared while waiting: the clear is what is left of it
    assert g.drain(limit=2) == {7: _goal(7), 3: None}
    assert g.drain(limit=2) == {}


def test_estop_fail_safe_merge_and_wake() -> None:
    woken: list[bool] = []
    e = EstopFlag(lambda: woken.append(True))
    e.offer_fetched([Estop(active=False), Estop(active=True, reason="web")])
    assert e.active and e.reason == "web" and woken == [True]
    e.on_estop(Estop(active=False))
    assert not e.active and e.changes == 2
    e.offer_fetched([Estop(active=True)])  # a live message was seen: the answer is ignored
    assert not e.active and woken == [True]
    e.on_estop(codec(Estop).decode(b'{"active": true, "reason": "op"}'))
    assert e.active and woken == [True, True]


def test_others_inbox_before_anything_is_seen_is_what_an_aged_out_one_gives() -> None:
    """The inbox's shortcut before any other robot was seen returns what the boards give
    once every robot seen has aged out: empty ids (int64), positions, velocities, spans."""
    from soccer.control.inbox import OthersInbox

    fresh, aged = OthersInbox({0, 1}), OthersInbox({0, 1})
    aged.add(5, 1.0, 2.0, 10.0)
    aged.add_unidentified(10.0, np.array([[0.5, 0.5]]))
    a, b = fresh.now(100.0), aged.now(100.0)
    assert fresh.received == 0 and aged.received == 1
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
    assert aged.now(10.1)[0].tolist() == [5, -1]  # (and seen, they are there)


def _store_one(b: PoseBoard, i: int, x: float, y: float, th: float, tc: float, cam: int,
               now: float) -> bool:
    """The statement of storing one robot's pose (what the compiled store does per row)."""
    if tc < b.t_capture[i]:
        b.out_of_order += 1
        return False
    b.pose[i] = (x, y, th)
    b.t_capture[i], b.arrival[i], b.camera[i] = tc, now, cam
    return True


def _complete(b: PoseBoard, tc: float, camera: int) -> bool:
    """The statement of a complete frame: every robot in view has it or was last seen by
    its camera."""
    if tc <= b._frame_tc[0]:
        return False
    exp = b.expected
    ok = (b.t_capture[exp] == tc) | (b.camera[exp] == camera)
    done = bool(exp.any() and ok.all())
    if done:
        b._frame_tc[0] = tc
    return done


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_a_frame_is_stored_as_pose_by_pose(seed: int) -> None:
    """`PoseBoard.on_frame` stores a frame's robots at once; the same board state, counts
    and completions as storing them one by one (`_store_one`), through out-of-order
    frames, NaN stamps, repeated stamps, foreign robots and a robot twice in one frame."""
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    ours = [0, 1, 2, 3, 5]
    a, b = PoseBoard(ours), PoseBoard(ours)
    t = 50.0
    for k in range(40):
        if rng.random() > 0.2:  # (else the same capture time again: another camera's)
            t += rng.uniform(-0.02, 0.03)
        tc = np.nan if rng.random() < 0.05 else t
        ids = rng.choice(8, size=int(rng.integers(0, 7)), replace=bool(rng.random() < 0.2))
        robots = [SimpleNamespace(robot_id=int(i), x=float(rng.normal()), y=float(rng.normal()),
                                  theta=float(rng.normal())) for i in ids]
        frame = SimpleNamespace(camera=int(rng.integers(0, 2)), t_capture=tc, robots=robots)
        a.snapshot(float(k))
        b.snapshot(float(k))
        got = a.on_frame(frame, float(k))
        with b._lock:  # the statement: one robot at a time
            b.frames += 1
            stored = False
            for r in robots:
                i = b.slot.get(r.robot_id)
                if i is not None:
                    b.received += 1
                    stored |= _store_one(b, i, r.x, r.y, r.theta, tc, frame.camera, float(k))
            want = stored and _complete(b, tc, frame.camera)
        assert got == want
        for f in ("pose", "t_capture", "arrival", "camera"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        assert (a.received, a.out_of_order, a.frames) == (b.received, b.out_of_order, b.frames)
