"""Avoidance (soccer/control/avoid.py, orca.py): the exact ORCA programme, reciprocity,
symmetric swaps, the pass-through of a robot with nothing in its way, blocked goals."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control.avoid import Avoider, AvoidParams
from soccer.control.loop import RefBank
from soccer.control.orca import orca_lines, solve_lines
from soccer.control.reference import plan_reference
from soccer.kernel.field import ROBOT_RADIUS_M

T = 1 / 60


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 5))
def test_solve_lines_is_the_optimum_of_the_programme(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    v_pref = rng.uniform(-1.2, 1.2, (1, 2))
    ang = rng.uniform(-np.pi, np.pi, (1, k))
    n = np.stack([np.cos(ang), np.sin(ang)], -1)
    point = rng.uniform(-0.6, 0.6, (1, k, 2))
    valid = np.ones((1, k), dtype=bool)
    v, ok = solve_lines(v_pref, point, n, valid, 1.0)
    g = np.linspace(-1.0, 1.0, 401)
    gx, gy = np.meshgrid(g, g)
    grid = np.stack([gx.ravel(), gy.ravel()], -1)
    inside = (np.hypot(*grid.T) <= 1.0) & (
        ((grid[:, None, :] - point[0][None]) * n[0][None]).sum(-1) >= 0).all(1)
    if ok[0]:
        assert (((v[0] - point[0]) * n[0]).sum(-1) >= -1e-7).all()
        assert np.hypot(*v[0]) <= 1.0 + 1e-7
        if inside.any():  # no feasible grid point is clearly closer to v_pref
            best = np.hypot(*(grid[inside] - v_pref[0]).T).min()
            assert np.hypot(*(v[0] - v_pref[0])) <= best + 1e-9
    else:
        assert not inside.any()


@settings(max_examples=60, deadline=None)
@given(st.floats(0.2, 1.0), st.floats(-0.3, 0.3), st.floats(0.1, 0.8))
def test_reciprocal_orca_velocities_do_not_collide_within_the_horizon(
    dist: float, offset: float, speed: float
) -> None:
    """Two agents, each taking half: their new velocities keep them apart for tau."""
    p = np.array([[0.0, 0.0], [dist, offset]])
    vel = np.array([[speed, 0.0], [-speed, 0.0]])
    r, tau = 2 * ROBOT_RADIUS_M, 1.0
    if np.hypot(dist, offset) <= r:
        return
    rel_p = np.array([[p[1] - p[0]], [p[0] - p[1]]])
    rel_v = np.array([[vel[0] - vel[1]], [vel[1] - vel[0]]])
    point, nrm = orca_lines(rel_p, rel_v, vel[:, None, :], np.full((2, 1), r),
                            np.full((2, 1), 0.5), tau, T)
    v, ok = solve_lines(vel, point, nrm, np.ones((2, 1), dtype=bool), 2.0)
    assert ok.all()
    ts = np.linspace(0.0, tau, 200)
    gap = np.hypot(*((p[1] + np.outer(ts, v[1])) - (p[0] + np.outer(ts, v[0]))).T)
    assert gap.min() >= r - 1e-6


def _carrots(starts: np.ndarray, goals: np.ndarray, method: str, seconds: float = 15.0):  # noqa: ANN202
    n = len(starts)
    av = Avoider(n, T, AvoidParams(method=method))
    rb = RefBank(n, T / 4)
    for i in range(n):
        rb.set(i, plan_reference(starts[i], goals[i], 0.0))
    av.reset(np.ones(n, dtype=bool), starts)
    closest, arrived, res = np.inf, None, None
    for k in range(int(seconds / T)):
        t = k * T
        nxt, vel = rb.sample(t + T)
        res = av.step(t, rb.sample(t)[0], nxt, vel, np.ones(n, dtype=bool), starts, goals,
                      rb.done(t + T))
        d = np.hypot(*(av.xy[:, None] - av.xy[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        closest = min(closest, d.min())
        if arrived is None and (np.hypot(*(av.xy - goals[:, :2]).T) < 1e-6).all():
            arrived = t
    return closest, arrived, res, av


def test_head_on_swap_resolves_by_keeping_right() -> None:
    s = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, np.pi]])
    g = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, np.pi]])
    for method in ("orca", "sample"):
        closest, arrived, _, _ = _carrots(s, g, method)
        assert arrived is not None, method  # no deadlock in the exactly symmetric swap
        assert closest >= 2 * ROBOT_RADIUS_M + 0.5 * AvoidParams().margin_m, (method, closest)
    closest, _, _, _ = _carrots(s, g, "none")
    assert closest < 0.02  # without avoidance they would drive through each other


def test_six_robot_mirror_swap_of_carrots() -> None:
    a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    s = np.stack([1 + 0.5 * np.cos(a), 1 + 0.5 * np.sin(a), a + np.pi], -1)
    g = np.stack([1 - 0.5 * np.cos(a), 1 - 0.5 * np.sin(a), a + np.pi], -1)
    closest, arrived, _, _ = _carrots(s, g, "orca")
    assert arrived is not None and arrived < 10.0
    assert closest >= 2 * ROBOT_RADIUS_M + 0.5 * AvoidParams().margin_m


def test_nothing_in_the_way_is_the_nominal_reference_bit_for_bit() -> None:
    s, g = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 2.0, np.pi / 2]])
    av = Avoider(1, T)
    rb = RefBank(1, T / 4)
    rb.set(0, plan_reference(s[0], g[0], 0.0))
    av.reset(np.ones(1, dtype=bool), s)
    far = np.array([[-0.9, 2.5]])  # another robot, far away
    for k in range(400):
        t = k * T
        nxt, vel = rb.sample(t + T)
        res = av.step(t, rb.sample(t)[0], nxt, vel, np.ones(1, dtype=bool), s, g,
                      rb.done(t + T), far, np.zeros((1, 2)))
        assert np.array_equal(res.ref_next, nxt) and np.array_equal(res.ref_vel, vel)
        assert not res.active.any()


def test_goal_on_a_standing_robot_ends_blocked_at_the_margin() -> None:
    s, g = np.array([[0.0, 1.0, 0.0]]), np.array([[1.0, 1.0, 0.0]])
    av = Avoider(1, T)
    rb = RefBank(1, T / 4)
    rb.set(0, plan_reference(s[0], g[0], 0.0))
    av.reset(np.ones(1, dtype=bool), s)
    other = np.array([[1.0, 1.0]])
    for k in range(int(8 / T)):
        t = k * T
        nxt, vel = rb.sample(t + T)
        res = av.step(t, rb.sample(t)[0], nxt, vel, np.ones(1, dtype=bool), s, g,
                      rb.done(t + T), other, np.zeros((1, 2)))
    p = AvoidParams()
    assert res.blocked.all()
    gap = np.hypot(*(av.xy[0] - other[0]))
    assert 2 * ROBOT_RADIUS_M + p.other_margin_m - 1e-3 <= gap <= 2 * ROBOT_RADIUS_M + \
        p.other_margin_m + 0.02
    assert av.speed[0] < 1e-6


def test_loop_commands_identical_with_and_without_avoidance_when_alone() -> None:
    from soccer.control.loop import ControlLoop, LoopParams

    on = ControlLoop([3], LoopParams(avoid=AvoidParams()))
    off = ControlLoop([3], LoopParams())
    for lp in (on, off):
        lp.set_goal(3, (2.0, 2.0, np.pi / 2))
    rng = np.random.default_rng(4)
    pose = np.array([[0.0, 0.0, 0.0]])
    for k in range(300):
        t = 100.0 + k * T
        meas = pose + rng.normal(0, 0.002, (1, 3))
        a = on.tick(t, meas, np.array([t - 0.15]), False, np.array([[-0.9, -0.5]]),
                    np.zeros((1, 2)))
        b = off.tick(t, meas, np.array([t - 0.15]), False)
        assert np.array_equal(a.omega_left, b.omega_left)
        assert np.array_equal(a.omega_right, b.omega_right)
        assert np.array_equal(a.reference, b.reference, equal_nan=True)
        pose = pose + np.array([[a.v[0] * T * np.cos(pose[0, 2]), a.v[0] * T * np.sin(pose[0, 2]),
                                 a.omega[0] * T]])


def test_telemetry_fields_of_avoidance() -> None:
    from soccer.control.avoid_view import avoid_telemetry
    from soccer.control.loop import ControlLoop, LoopParams
    from soccer.kernel.messages import Command, Telemetry, decode, encode

    lp = ControlLoop([0, 1], LoopParams(avoid=AvoidParams()))
    lp.set_goal(0, (1.0, 1.0, 0.0))
    lp.set_goal(1, (0.0, 1.0, np.pi))
    pose = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, np.pi]])
    states: set[str] = set()
    for k in range(60):
        t = 50.0 + k * T
        res = lp.tick(t, pose, np.full(2, t - 0.05), False)
        avoid, gaps, paths = avoid_telemetry(lp, res)
        states |= set(avoid)
        assert all(g is not None and g > 0 for g in gaps)
        assert paths[0] is not None and 2 <= len(paths[0]) <= 64
        msg = Telemetry(robot_id=0, t=t, state="tracking", controller="pfc-delay",
                        command=Command(v=0, omega=0, omega_left=0, omega_right=0),
                        avoidance=avoid[0], min_gap=gaps[0], path=paths[0])  # type: ignore[arg-type]
        assert decode(Telemetry, encode(msg)) == msg
    assert "avoiding" in states  # they start head-on, 1 m apart
    off = ControlLoop([0], LoopParams())
    off.set_goal(0, (1.0, 1.0, 0.0))
    assert avoid_telemetry(off, off.tick(1.0, pose[:1], np.array([0.95]), False)) == (
        ["off"], [None], [None])


def test_a_carrot_waits_for_a_robot_that_fell_behind() -> None:
    """The leash (AvoidParams.leash_m): a robot that does not move (a starved simulator,
    as live under load) keeps its carrot within twice the leash instead of the carrot
    running on along the nominal, whether its predicted pose shows it ("predicted") or
    only the camera does (the predictor assumed it drove: "seen"); a robot that follows
    leaves the carrot on the nominal. Alone, a carrot does not wait (the paper's runs)."""
    s, g = np.array([[0.0, 1.0, 0.0]]), np.array([[2.0, 1.0, 0.0]])
    p = AvoidParams()
    for mode in ("follows", "predicted", "seen"):
        av = Avoider(1, T, p)
        rb = RefBank(1, T / 4)
        rb.set(0, plan_reference(s[0], g[0], 0.0))
        av.reset(np.ones(1, dtype=bool), s)
        waited = 0
        for k in range(int(3 / T)):
            t = k * T
            nxt, vel = rb.sample(t + T)
            # the predicted position: the robot stands, or tracks its carrot (the predictor
            # assumes the commands were followed)
            est = {"predicted": s[:, :2], "follows": nxt[:, :2], "seen": av.xy.copy()}[mode]
            behind = np.hypot(*(av.xy - s[:, :2]).T) if mode == "seen" else np.zeros(1)
            # a standing robot 1 m to the side: within sensing range, never in the way (the
            # leash only holds with another robot around)
            res = av.step(t, rb.sample(t)[0], nxt, vel, np.ones(1, dtype=bool), s, g,
                          rb.done(t + T), np.array([[1.0, 2.0]]), np.zeros((1, 2)),
                          estimate=est, behind=behind)
            waited += int(res.waiting is not None and res.waiting.any())
            lead = np.hypot(*(res.ref_next[0, :2] - s[0, :2]))
            if mode != "follows":
                assert lead <= 2 * p.leash_m + 0.02, (mode, k, lead)
        assert (waited == 0) == (mode == "follows"), mode


def test_alone_a_carrot_does_not_wait() -> None:
    s, g = np.array([[0.0, 1.0, 0.0]]), np.array([[2.0, 1.0, 0.0]])
    av, rb = Avoider(1, T), RefBank(1, T / 4)
    rb.set(0, plan_reference(s[0], g[0], 0.0))
    av.reset(np.ones(1, dtype=bool), s)
    for k in range(int(2 / T)):
        t = k * T
        nxt, vel = rb.sample(t + T)
        res = av.step(t, rb.sample(t)[0], nxt, vel, np.ones(1, dtype=bool), s, g,
                      rb.done(t + T), estimate=s[:, :2], behind=np.array([0.5]))
        assert np.array_equal(res.ref_next, nxt)
