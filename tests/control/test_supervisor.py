import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control.supervisor import (
    ESTOP,
    HOLDING,
    IDLE,
    STALE,
    TRACKING,
    Supervisor,
    SupervisorParams,
    goal_errors,
    pose_fresh,
)

P = SupervisorParams(expected_delay_s=0.15, stale_age_s=0.25, goal_tol_m=0.03)
NAN = float("nan")


def step(sup, t, tc, goal=True, new=False, done=False, dist=1.0, head=0.0, estop=False):
    n = sup.n
    return sup.step(
        t,
        np.full(n, tc, dtype=float),
        np.full(n, goal),
        np.full(n, new),
        np.full(n, done),
        np.full(n, dist, dtype=float),
        np.full(n, head, dtype=float),
        estop,
    )


def test_idle_without_goal_and_new_goal_starts_tracking_with_replan():
    sup = Supervisor(2, P)
    d = step(sup, 10.0, 9.9, goal=False)
    assert list(d.state) == [IDLE, IDLE] and d.zero.all() and not d.run.any()
    d = step(sup, 10.1, 10.0, new=True)
    assert list(d.state) == [TRACKING] * 2 and d.run.all() and d.replan.all() and d.reset.all()
    d = step(sup, 10.2, 10.1)
    assert d.run.all() and not d.replan.any() and not d.reset.any()


def test_stale_threshold_is_expected_delay_plus_stale_age():
    sup = Supervisor(1, P)
    step(sup, 0.0, 0.0, new=True)
    assert step(sup, 0.399, 0.0).state[0] == TRACKING
    d = step(sup, 0.401, 0.0)
    assert d.state[0] == STALE and d.zero[0] and d.reset[0]
    # poses come back: tracking again, on a fresh reference from the measured pose
    d = step(sup, 0.5, 0.45)
    assert d.state[0] == TRACKING and d.replan[0]


def test_no_pose_at_all_is_stale_when_a_goal_is_set():
    sup = Supervisor(1, P)
    d = step(sup, 5.0, NAN, new=True)
    assert d.state[0] == STALE and d.zero[0]


def test_holding_when_reference_done_and_within_tolerance_and_release_when_pushed():
    sup = Supervisor(1, P)
    step(sup, 0.0, 0.0, new=True)
    # reference not finished yet: keep tracking even when close
    assert step(sup, 0.1, 0.05, done=False, dist=0.01).state[0] == TRACKING
    # finished but out of tolerance: keep tracking
    assert step(sup, 0.2, 0.15, done=True, dist=0.05).state[0] == TRACKING
    assert step(sup, 0.2, 0.15, done=True, dist=0.01, head=0.5).state[0] == TRACKING
    d = step(sup, 0.3, 0.25, done=True, dist=0.01, head=0.05)
    assert d.state[0] == HOLDING and d.zero[0] and d.reset[0]
    # small drift inside the hysteresis band: still holding
    assert step(sup, 0.4, 0.35, done=True, dist=0.06).state[0] == HOLDING
    d = step(sup, 0.5, 0.45, done=True, dist=0.2)
    assert d.state[0] == TRACKING and d.replan[0]


def test_estop_zeroes_everyone_and_release_replans():
    sup = Supervisor(3, P)
    step(sup, 0.0, 0.0, new=True)
    d = step(sup, 0.1, 0.05, estop=True)
    assert (d.state == ESTOP).all() and d.zero.all() and not d.run.any()
    d = step(sup, 0.2, 0.15, estop=True, new=True)  # a goal set during the e-stop waits
    assert (d.state == ESTOP).all()
    d = step(sup, 0.3, 0.25)
    assert (d.state == TRACKING).all() and d.replan.all()


def test_new_goal_while_holding_replans():
    sup = Supervisor(1, P)
    step(sup, 0.0, 0.0, new=True)
    step(sup, 0.1, 0.05, done=True, dist=0.0)
    d = step(sup, 0.2, 0.15, new=True, dist=1.0)
    assert d.state[0] == TRACKING and d.replan[0]


def test_rows_are_independent():
    sup = Supervisor(3, P)
    d = sup.step(
        1.0,
        np.array([0.9, 0.1, 0.9]),
        np.array([True, True, False]),
        np.array([True, True, False]),
        np.zeros(3, bool),
        np.ones(3),
        np.zeros(3),
        False,
    )
    assert list(d.state) == [TRACKING, STALE, IDLE]
    assert list(d.run) == [True, False, False]


def test_helpers():
    assert list(pose_fresh(1.0, np.array([0.9, 0.5, NAN]), 0.4)) == [True, False, False]
    pose, goal = np.array([[0.0, 0.0, math.pi - 0.1]]), np.array([[3.0, 4.0, -math.pi]])
    dist, head = goal_errors(pose, goal)
    assert dist[0] == pytest.approx(5.0) and head[0] == pytest.approx(0.1)


def test_bad_params_rejected():
    with pytest.raises(ValueError, match="stale_age_s"):
        SupervisorParams(stale_age_s=-1.0)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 2.0), st.booleans(), st.booleans(), st.booleans(),
            st.floats(0.0, 1.0), st.booleans(),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_never_runs_on_stale_pose_or_estop_or_without_goal(steps):
    sup = Supervisor(1, P)
    t = 100.0
    for age, goal, new, done, dist, estop in steps:
        t += 1 / 60
        d = step(sup, t, t - age, goal=goal, new=new, done=done, dist=dist, estop=estop)
        if estop or not goal or age > P.max_pose_age_s:
            assert not d.run[0] and d.zero[0]
        assert d.run[0] != d.zero[0]
        assert (not d.replan[0]) or d.reset[0]


def test_reapproach_once_per_reference_on_the_first_frame_after_it_ended():
    sup = Supervisor(1, P)
    one = np.ones(1, dtype=bool)

    def st(t, done, seen, dist, new=False):
        return sup.step(t, np.array([t - 0.15]), one, np.array([new]), np.array([done]),
                        np.array([dist]), np.array([0.0]), False, np.array([seen]))

    assert st(1.0, False, False, 1.0, new=True).replan[0]  # new goal
    d = st(2.0, True, False, 0.05)  # reference ended, camera not there yet
    assert d.state[0] == TRACKING and not d.replan[0]
    d = st(2.1, True, True, 0.05)  # first frame after the end, 5 cm off: re-approach
    assert d.replan[0] and d.reapproach[0] and d.state[0] == TRACKING
    d = st(2.2, True, True, 0.05)  # still the old reference's frames: not again
    assert not d.replan[0]
    d = st(3.0, True, False, 0.05)  # the re-approach reference has ended
    d = st(3.2, True, True, 0.025)  # seen within max(tol 3 cm, 2 cm): hold, no re-approach
    assert d.state[0] == HOLDING and not d.reapproach[0]
    # without ref_seen_done (old callers) there is never a re-approach
    sup2 = Supervisor(1, P)
    step(sup2, 1.0, 0.9, new=True)
    assert not step(sup2, 2.0, 1.9, done=True, dist=0.05).replan[0]


def test_a_goal_already_reached_is_held_not_replanned():
    # a control restart re-fetches the goal its robot already sits on (6 mm off, same
    # heading): planning turn-drive-turn towards a noise-defined bearing spun robots 130°
    sup = Supervisor(1, P)
    d = step(sup, 10.0, 9.9, new=True, dist=0.006, head=0.01)
    assert list(d.state) == [HOLDING] and not d.replan.any() and d.zero.all()
    # pushed off it later: released, replanned as from holding
    d = step(sup, 10.1, 10.0, dist=0.2)
    assert list(d.state) == [TRACKING] and d.replan.all()
    # e-stop released at the goal: held too
    step(sup, 10.2, 10.1, estop=True)
    d = step(sup, 10.3, 10.2, dist=0.004)
    assert list(d.state) == [HOLDING] and not d.replan.any()
