"""Robot-robot contact: disks never interpenetrate, impacts are inelastic, contacts counted."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.robot import RobotParams
from soccer.simbot.contact import ContactState, pair_distances, resolve
from soccer.simbot.world import World, WorldParams

TWO_R = 2 * ROBOT_RADIUS_M


def _separated(rng: np.random.Generator, n: int) -> np.ndarray:
    """n non-overlapping centres in a 1 m square."""
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform(0.0, 1.0, 2)
        if all(np.hypot(*(p - q)) >= TWO_R for q in pts):
            pts.append(p)
    return np.array(pts)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 12), st.integers(0, 2**31 - 1), st.floats(0.001, 0.05))
def test_no_overlap_and_momentum_kept(n: int, seed: int, step_m: float) -> None:
    rng = np.random.default_rng(seed)
    prev = _separated(rng, n)
    move = rng.normal(0.0, step_m, (n, 2))
    state = ContactState(n)
    out = resolve(prev + move, prev, state)
    assert pair_distances(out).min() >= TWO_R - 1e-4 - 1e-12
    # equal masses, no walls: the corrections are internal forces and sum to zero
    assert np.allclose((out - (prev + move)).sum(axis=0), 0.0, atol=1e-12)
    assert (state.contacts >= 0).all()


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 0.03), st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi),
       st.floats(0.0, 0.03))
def test_two_robots_never_jump_more_than_their_approach(
    a: float, ang_a: float, ang_b: float, b: float
) -> None:
    prev = np.array([[0.0, 0.0], [TWO_R + 0.001, 0.0]])
    move = np.array([[a * np.cos(ang_a), a * np.sin(ang_a)],
                     [b * np.cos(ang_b), b * np.sin(ang_b)]])
    xy = prev + move
    out = resolve(xy, prev, ContactState(2))
    rel = float(np.hypot(*(move[0] - move[1])))
    # each robot is moved back by at most half the relative motion of the step
    assert (np.hypot(*(out - xy).T) <= 0.5 * rel + 1e-9).all()
    assert np.hypot(*(out[0] - out[1])) >= TWO_R - 1e-4


def _world(poses: list[list[float]], **kw: object) -> World:
    return World(list(range(len(poses))), poses, None, WorldParams(**kw))  # type: ignore[arg-type]


def test_head_on_robots_stop_and_count_one_contact_each() -> None:
    w = _world([[0.0, 1.0, 0.0], [0.5, 1.0, np.pi]])
    rng = np.random.default_rng(1)
    closest = np.inf
    for _ in range(600):  # 3 s at 15 rad/s (0.3 m/s) each
        w.step([[15.0, 15.0], [15.0, 15.0]], 0.005, rng)
        closest = min(closest, float(np.hypot(*(w.poses[0, :2] - w.poses[1, :2]))))
    assert closest >= TWO_R - 1e-3
    assert abs(w.poses[0, 0] + w.poses[1, 0] - 0.5) < 0.02  # they met in the middle and stopped
    assert list(w.contacts) == [1, 1]


def test_driving_robot_pushes_a_resting_one() -> None:
    w = _world([[0.0, 1.0, 0.0], [0.2, 1.0, 0.0]], robot=RobotParams(slip=0.0))
    rng = np.random.default_rng(0)
    for _ in range(400):
        w.step([[20.0, 20.0], [0.0, 0.0]], 0.005, rng)
    assert w.poses[1, 0] > 0.35  # pushed along
    assert abs(np.hypot(*(w.poses[0, :2] - w.poses[1, :2])) - TWO_R) < 2e-3  # in contact
    assert list(w.contacts) == [1, 1]


def test_pinned_against_a_wall_and_no_contact_without_the_model() -> None:
    y = FIELD.y_max - ROBOT_RADIUS_M
    w = _world([[1.0, y - 0.3, np.pi / 2], [1.0, y, 0.0]])
    rng = np.random.default_rng(2)
    for _ in range(400):
        w.step([[30.0, 30.0], [0.0, 0.0]], 0.005, rng)
        assert np.hypot(*(w.poses[0, :2] - w.poses[1, :2])) >= TWO_R - 1e-3
        assert FIELD.contains(w.poses[:, 0], w.poses[:, 1], ROBOT_RADIUS_M - 1e-9).all()
    ghost = _world([[0.0, 1.0, 0.0], [0.5, 1.0, np.pi]], contact=False)
    for _ in range(600):
        ghost.step([[15.0, 15.0], [15.0, 15.0]], 0.005, rng)
    assert ghost.poses[0, 0] > ghost.poses[1, 0]  # passed through each other
    assert list(ghost.contacts) == [0, 0]
