"""The pure world: robot model stepping, walls, ball."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.robot import RobotParams, initial_state, plant_step
from soccer.simbot.world import World, WorldParams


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


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 60), st.floats(-60, 60), st.floats(-60, 60))
def test_advance_to_switches_the_command_exactly_at_its_arrival(
    k: int, wl: float, wr: float
) -> None:
    """Integrating to a command's arrival and then on gives the piecewise-constant input
    switched there, whatever the step rate (no slip: deterministic): 200 Hz steps split at
    an arrival in the middle of a step agree with fine 0.1 ms steps of the same input
    better than the same 200 Hz steps switching at the next step boundary do."""
    t_switch = k * 0.005 + 0.0025
    params = WorldParams(robot=RobotParams(slip=0.0))
    first, second = np.array([[30.0, 30.0]]), np.array([[wl, wr]])
    rng = np.random.default_rng(0)

    def run(switch_at: float, max_dt: float, split: bool) -> np.ndarray:
        w = World([0], [[0.0, 0.0, 0.0]], None, params)
        cmd = {"now": first}
        n = w.advance_to(switch_at, lambda _t: cmd["now"], max_dt, rng) if split else 0
        cmd["now"] = second if split else cmd["now"]
        n += w.advance_to(0.4, (lambda _t: cmd["now"]) if split else
                          (lambda t: first if t < switch_at - 1e-12 else second), max_dt, rng)
        assert w.t == 0.4 and n >= 0.4 / max_dt - 1
        return w.poses[0]

    fine = run(t_switch, 0.0001, split=False)
    exact = run(t_switch, 0.005, split=True)
    boundary = run(t_switch + 0.0025, 0.005, split=True)  # what fixed steps used to do
    assert np.hypot(*(exact - fine)[:2]) < 5e-4 and abs(exact[2] - fine[2]) < 2e-3
    moved = abs(np.hypot(*(boundary - fine)[:2])) + abs(boundary[2] - fine[2])
    if moved > 1e-3:  # the command change mattered: the exact switch is clearly closer
        assert np.hypot(*(exact - fine)[:2]) + abs(exact[2] - fine[2]) < moved / 2


def test_advance_to_ignores_spans_under_a_tenth_of_a_millisecond() -> None:
    w = World([0], [[0.0, 0.0, 0.0]], None)
    w.t = 5.0
    assert w.advance_to(5.00005, lambda _t: np.array([[10.0, 10.0]]), 0.005,
                        np.random.default_rng(0)) == 0
    assert w.t == 5.0 and w.advance_to(4.0, lambda _t: np.zeros((1, 2)), 0.005,
                                       np.random.default_rng(0)) == 0
