"""The control service's bus callbacks (soccer/control/intake.py), without a bus."""

from __future__ import annotations

import time

from soccer.control.inbox import EstopFlag, GoalInbox, OthersInbox, PeersInbox, PoseBoard
from soccer.control.intake import Intake
from soccer.fabric.bus import keys
from soccer.fabric.port import Sample
from soccer.kernel.messages import (
    DetectedRobot,
    DetectionFrame,
    Estop,
    Goal,
    Pose,
    encode,
)


def _intake(avoid: bool = True) -> tuple[Intake, list[int]]:
    done: list[int] = []
    ours = {0, 1}
    board = PoseBoard(sorted(ours))
    i = Intake(board, GoalInbox(), EstopFlag(), OthersInbox(ours), PeersInbox(ours, "me"),
               avoid=avoid, on_complete=lambda: done.append(1))
    return i, done


def _frame(t: float, rids: list[int]) -> bytes:
    return encode(DetectionFrame(camera=0, frame=1, t_capture=t, t_sent=t, robots=[
        DetectedRobot(robot_id=r, x=0.1 * r, y=0.0, theta=0.0, confidence=1.0) for r in rids]))


def test_a_frame_is_stored_others_kept_and_completion_reported() -> None:
    i, done = _intake()
    t = time.time()
    i.on_detections(Sample(keys.detections(0), _frame(t, [0, 1, 7])))
    assert i.board.t_capture.tolist() == [t, t]
    assert i.others.received == 1  # robot 7, another instance's: an obstacle
    assert i.others.now(t)[0].tolist() == [7]
    i.board.snapshot(time.monotonic())  # both in view now
    i.on_detections(Sample(keys.detections(0), _frame(t + 0.02, [0, 1])))
    assert done == [1]
    no_avoid, _ = _intake(avoid=False)
    no_avoid.on_detections(Sample(keys.detections(0), _frame(t, [7])))
    assert no_avoid.others.received == 0


def test_bad_input_is_counted_and_dropped_never_raised() -> None:
    i, done = _intake()
    for payload in (b"", b"{", b'{"camera": "x"}', b"\xff" * 100):
        i.on_detections(Sample(keys.detections(0), payload))
        i.on_pose(0, Sample(keys.pose(0), payload))
        i.on_goal(0, Sample(keys.goal(0), payload))
        i.on_estop(Sample(keys.ESTOP, payload))
        i.on_intent(Sample(keys.intent("other"), payload))
        i.on_unidentified(Sample(keys.detections(0), payload))
        i.on_any_pose(Sample(keys.pose(5), payload))
    assert i.board.rejected == 8 and done == []
    assert i.goals.drain() == {} and not i.estop.active


def test_poses_goals_and_estop() -> None:
    i, _ = _intake()
    t = time.time()
    pose = encode(Pose(robot_id=1, x=1.0, y=2.0, theta=0.5, t_capture=t, t_sent=t, camera=0,
                       frame=3, confidence=1.0))
    i.on_pose(1, Sample(keys.pose(1), pose, attachment=keys.DERIVED))  # vision's copy
    assert not i.board.received
    i.on_any_pose(Sample(keys.pose(1), pose))  # a user's own vision
    assert i.board.pose[1].tolist() == [1.0, 2.0, 0.5]
    i.on_goal(0, Sample(keys.goal(0), encode(Goal(robot_id=0, x=1.0, y=1.0, theta=0.0))))
    i.on_goal(1, Sample(keys.goal(1), b"", kind="delete"))
    got = i.goals.drain()
    assert got[0] is not None and got[0].x == 1.0 and got[1] is None
    i.on_estop(Sample(keys.ESTOP, encode(Estop(active=True, reason="test"))))
    assert i.estop.active
