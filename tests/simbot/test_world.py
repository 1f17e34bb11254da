"""The pure world: robot model stepping, walls, ball."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from host.field import FIELD, ROBOT_RADIUS_M
from simbot.model import RobotParams, initial_state, plant_step
from simbot.world import World, WorldParams


def test_world_matches_model_inside_field() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    w = World([0, 1], poses, None)
    st = initial_state(poses)
    rng1, rng2 = np.random.default_rng(5), np.random.default_rng(5)
    cmd = np.array([[20.0, 20.0], [10.0, 15.0]])
    for _ in range(200):
        w.step(cmd, 0.005, rng1)
        st = plant_step(st, cmd, 0.005, RobotParams(), rng2)
    assert np.allclose(w.poses, st.pose)
    assert w.poses[0, 0] > 0.3


@settings(max_examples=25, deadline=None)
@given(st.floats(-100, 100), st.floats(-100, 100), st.floats(-np.pi, np.pi))
def test_robots_stay_inside_walls(wl: float, wr: float, th: float) -> None:
    w = World([0], [[2.8, 2.4, th]], None)
    rng = np.random.default_rng(0)
    for _ in range(400):
        w.step([[wl, wr]], 0.005, rng)
        assert FIELD.contains(w.poses[:, 0], w.poses[:, 1], ROBOT_RADIUS_M - 1e-9).all()


def test_ball_rolls_slows_bounces_and_is_pushed() -> None:
    w = World([0], [[0.0, 0.0, 0.0]], [2.5, 1.0])
    w.ball_vel[:] = [3.0, 0.0]
    rng = np.random.default_rng(0)
    for _ in range(200):
        w.step([[0.0, 0.0]], 0.005, rng)
    assert w.ball is not None
    assert w.ball[0] <= FIELD.x_max - 0.02 and w.ball_vel[0] < 0  # bounced off the far wall
    speed = np.hypot(*w.ball_vel)
    assert speed < 3.0
    # a robot driving into a resting ball pushes it ahead
    w2 = World([0], [[0.0, 1.0, 0.0]], [0.2, 1.0], WorldParams())
    for _ in range(200):
        w2.step([[40.0, 40.0]], 0.005, rng)
    assert w2.ball is not None and w2.ball[0] > w2.poses[0, 0]
    assert np.hypot(*(w2.ball - w2.poses[0, :2])) >= ROBOT_RADIUS_M
