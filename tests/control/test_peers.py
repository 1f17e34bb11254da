"""Other control instances' intents (soccer/control/peers.py): freshness, rolling to now,
the merge with pose-extrapolated robots, and the codec round trip of an instance's intent."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control.avoid import AvoidParams
from soccer.control.loop import ControlLoop, LoopParams
from soccer.control.peers import INTENT, PeerIntents, PeerParams, intent_of, merge
from soccer.kernel.messages import Intent, IntentRobot, decode, encode

finite = st.floats(-3.0, 3.0, allow_nan=False)


def _robot(rid: int, x: float, y: float, vx: float = 0.0, vy: float = 0.0,
           active: bool = True) -> IntentRobot:
    return IntentRobot(robot_id=rid, x=x, y=y, vx=vx, vy=vy, active=active, excess_m=0.0)


@settings(max_examples=50, deadline=None)
@given(finite, finite, st.floats(-2, 2), st.floats(-2, 2), st.floats(0.0, 0.49))
def test_fresh_intent_is_rolled_to_now(x: float, y: float, vx: float, vy: float,
                                       age: float) -> None:
    p = PeerIntents(exclude={0})
    p.add(100.0, [_robot(3, x, y, vx, vy)])
    v = p.now(100.0 + age)
    assert v.ids.tolist() == [3] and v.active.tolist() == [True]
    np.testing.assert_allclose(v.xy[0], [x + vx * age, y + vy * age], atol=1e-9)
    np.testing.assert_allclose(v.vel[0], [vx, vy])


def test_stale_ours_and_older_intents_are_not_used() -> None:
    p = PeerIntents(exclude={0}, params=PeerParams(max_age_s=0.5))
    p.add(10.0, [_robot(0, 1, 1), _robot(4, 1.0, 2.0), _robot(5, 0.0, 0.0)])
    p.add(9.0, [_robot(4, 9.0, 9.0)])  # older than what is held
    v = p.now(10.2)
    assert v.ids.tolist() == [4, 5]
    np.testing.assert_allclose(v.xy[0], [1.0, 2.0])
    assert p.now(10.6).ids.size == 0  # all stale: the pose extrapolation takes over


def test_merge_takes_peers_from_their_intent_and_the_rest_from_poses() -> None:
    p = PeerIntents()
    p.add(1.0, [_robot(3, 0.5, 0.5, active=False)])
    nb = merge(np.array([3, 7]), np.array([[9.0, 9.0], [1.0, 1.0]]), np.ones((2, 2)),
               np.array([0.8, 0.8]), p.now(1.0))
    np.testing.assert_allclose(nb.xy, [[1.0, 1.0], [0.5, 0.5]])
    assert nb.peer.tolist() == [False, True] and nb.moving.tolist() == [False, False]
    np.testing.assert_allclose(nb.span, [0.8, 0.0])


def test_intent_of_a_loop_round_trips_through_the_codec() -> None:
    loop = ControlLoop([2, 5], LoopParams(avoid=AvoidParams()))
    loop.set_goal(2, (1.0, 0.0, 0.0))
    pose = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    for k in range(30):
        loop.tick(100.0 + k / 60, pose, np.full(2, 100.0 + k / 60 - 0.15), False)
    m = intent_of(loop, "a", 100.0 + 29 / 60)
    back = decode(Intent, INTENT.encode(m))
    assert encode(back) == INTENT.encode(m)
    by = {r.robot_id: r for r in back.robots}
    assert by[2].active and not by[5].active
    assert by[2].vx > 0.05 and by[2].path and len(by[2].path) == 4
    assert (by[5].x, by[5].y, by[5].vx) == (1.0, 1.0, 0.0)
    assert abs(back.t - (100.0 + 30 / 60)) < 1e-9
