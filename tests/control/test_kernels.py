"""The compiled kernels (soccer/control/kernels.py) compute what the numpy statements do.

Each kernel is checked against the numpy code it replaced, kept next to it as `*_numpy`
(`FuzzyController.infer_numpy`, `CommandHistory.odometry_at_numpy`, `rollout_numpy`,
`DelayAwarePredictor.predict_numpy`, `PfcDelayCtl.command_numpy`, `Supervisor.step_numpy`,
`goal_errors_numpy`, `RefBank.sample_numpy`), on random (seeded, hypothesis) inputs with
NaN rows, resets and wrapped angles. Equal up to a few ulp: numpy's vectorised
transcendentals and `a**3` differ from libm's in the last bit now and then.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.control import avoid_numpy, kernels
from soccer.control.controllers import ControlParams, make_controller
from soccer.control.fuzzy import METHODS, paper_fuzzy
from soccer.control.loop import ControlLoop, LoopParams
from soccer.control.predictor import (
    CommandHistory,
    DelayAwarePredictor,
    rollout,
    rollout_numpy,
)
from soccer.control.refbank import RefBank
from soccer.control.reference import PlannerLimits
from soccer.control.supervisor import Supervisor, goal_errors, goal_errors_numpy
from soccer.kernel.kinematics import wrap_angle
from soccer.kernel.robot import RobotParams

TOL = dict(rtol=1e-12, atol=1e-12, equal_nan=True)
angles = st.floats(-1e4, 1e4, allow_nan=False) | st.sampled_from(
    [math.pi, -math.pi, 0.0, -0.0, 2 * math.pi, -3 * math.pi, math.nextafter(math.pi, 4.0)])


@settings(deadline=None)
@given(a=angles)
def test_wrap_is_wrap_angle_bit_for_bit(a: float) -> None:
    assert kernels.wrap(a) == float(wrap_angle(a))
    assert math.copysign(1.0, kernels.wrap(a)) == math.copysign(1.0, float(wrap_angle(a)))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 40))
def test_fuzzy_kernel_is_the_numpy_engine(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    et = rng.uniform(-4.0, 4.0, n)
    ed = rng.uniform(-0.3, 0.3, n)
    et[rng.random(n) < 0.2] = 0.0  # the no-rule corner and exact set centres
    ed[rng.random(n) < 0.2] = 0.0
    et[rng.random(n) < 0.1] = math.pi / 3
    for m in METHODS:
        f = paper_fuzzy(m)
        for a, b in zip(f.infer(et, ed), f.infer_numpy(et, ed), strict=True):
            np.testing.assert_allclose(a, b, **TOL)


def _history(seed: int, n: int, substeps: int, fresh: float) -> CommandHistory:
    rng = np.random.default_rng(seed)
    h = CommandHistory(n, 30, RobotParams(), substeps)
    T = 1 / 60
    for k in range(int(rng.integers(1, 60))):  # wraps the ring of 30 now and then
        if rng.random() < fresh:
            h.reset(rng.random(n) < 0.3)
        h.record(k * T, rng.uniform(-90.0, 90.0, (n, 2)))
    return h


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 12), substeps=st.integers(1, 3))
def test_odometry_and_rollout_kernels_are_the_numpy_ones(seed: int, n: int,
                                                         substeps: int) -> None:
    rng = np.random.default_rng(seed)
    h = _history(seed, n, substeps, fresh=0.1)
    t_last = float(np.nanmax(h.t))
    tq = rng.uniform(-0.2, t_last + 0.1, 2 * n)
    tq[rng.random(2 * n) < 0.1] = np.nan
    np.testing.assert_allclose(h.odometry_at(tq), h.odometry_at_numpy(tq), **TOL)
    pose = rng.uniform(-3.0, 3.0, (n, 3))
    tc = t_last - rng.uniform(0.0, 0.8, n)
    tc[rng.random(n) < 0.1] = np.nan
    np.testing.assert_allclose(rollout(h, pose, tc, t_last + 1 / 60),
                               rollout_numpy(h, pose, tc, t_last + 1 / 60), **TOL)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 12))
def test_delay_aware_kernel_is_the_numpy_predictor(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    h = _history(seed, n, 1, fresh=0.05)
    a = DelayAwarePredictor(h, gain=0.5, gain_theta=0.25)
    b = copy.deepcopy(a)
    b.h = h
    t = float(np.nanmax(h.t))
    truth = rng.uniform(-2.0, 2.0, (n, 3))
    for k in range(6):  # repeated frames, new frames, jumps above the snap, rows not ok
        tc = np.full(n, t - 0.3 + (k // 2) * 0.05)
        pose = truth + rng.normal(0.0, 0.3 if k == 3 else 0.01, (n, 3))
        ok = rng.random(n) > 0.15
        pa = a.predict(pose, tc, t + 1 / 60, ok)
        pb = b.predict_numpy(pose, tc, t + 1 / 60, ok)
        np.testing.assert_allclose(pa, pb, **TOL)
        np.testing.assert_allclose(a.T, b.T, **TOL)
        assert np.array_equal(a.known, b.known)
        np.testing.assert_array_equal(a.last_tc, b.last_tc)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 12),
       actuation=st.sampled_from([0.0, 0.004]), all_ok=st.booleans())
def test_pfc_delay_command_kernel_is_the_numpy_law(seed: int, n: int, actuation: float,
                                                   all_ok: bool) -> None:
    rng = np.random.default_rng(seed)
    c = make_controller("pfc-delay", n, ControlParams(actuation_delay_s=actuation))
    pose = rng.uniform(-2.0, 2.0, (n, 3))
    ref = pose + rng.normal(0.0, 0.2, (n, 3))
    ref[:, 2] = wrap_angle(ref[:, 2] + rng.normal(0.0, 2.0, n))
    vel = np.column_stack([rng.uniform(-1.0, 1.5, n), rng.uniform(-4.0, 4.0, n)])
    vel[rng.random(n) < 0.2, 0] = 0.0
    tc = np.full(n, -0.1)
    if not all_ok:
        pose[rng.random(n) < 0.3] = np.nan
    prep = c.prepare(0.0, pose, tc, ref, vel, np.full((n, 3), np.nan))
    ref2 = ref.copy()
    if not all_ok:  # the reference reshaped after prepare, NaN on some rows
        ref2[rng.random(n) < 0.3] = np.nan
    c2 = copy.deepcopy(c)
    a = c.command(prep, ref2, vel)  # type: ignore[attr-defined]
    b = c2.command_numpy(prep, ref2, vel)  # type: ignore[attr-defined]
    for name in ("v", "omega", "omega_left", "omega_right", "predicted", "compensated", "error"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), **TOL, err_msg=name)
    np.testing.assert_allclose(c.history.cmd, c2.history.cmd, **TOL)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 20), estop=st.booleans(),
       seen=st.booleans())
def test_supervisor_kernel_is_the_numpy_state_machine(seed: int, n: int, estop: bool,
                                                      seen: bool) -> None:
    rng = np.random.default_rng(seed)
    a = Supervisor(n)
    a.state = rng.integers(0, 5, n).astype(np.int8)
    a._seen_done = rng.random(n) < 0.5
    b = copy.deepcopy(a)
    t = 10.0
    tc = t - rng.uniform(0.0, 0.6, n)
    tc[rng.random(n) < 0.2] = np.nan
    pose = rng.uniform(-0.1, 0.1, (n, 3))
    pose[rng.random(n) < 0.1] = np.nan
    goal = rng.uniform(-0.1, 0.1, (n, 3))
    dist, head = goal_errors(pose, goal)
    dn, hn = goal_errors_numpy(pose, goal)
    np.testing.assert_array_equal(dist, dn)
    np.testing.assert_array_equal(head, hn)
    args = (t, tc, rng.random(n) < 0.8, rng.random(n) < 0.3, rng.random(n) < 0.5, dist, head,
            estop, (rng.random(n) < 0.5) if seen else None)
    da, db = a.step(*args), b.step_numpy(*args)
    for f in ("state", "run", "zero", "replan", "reset", "reapproach"):
        np.testing.assert_array_equal(getattr(da, f), getattr(db, f), err_msg=f)
    np.testing.assert_array_equal(a._seen_done, b._seen_done)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 6))
def test_reference_lookup_kernel_is_the_numpy_one(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    bank = RefBank(n, 1 / 240)
    lim = PlannerLimits()
    for i in range(n):
        if rng.random() < 0.8:
            bank.set(i, lim.plan(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), 0.0))
    for t in (-1.0, 0.0, 0.37, 2.5, 100.0, np.inf):
        for a, b in zip(bank.sample(t), bank.sample_numpy(t), strict=True):
            np.testing.assert_array_equal(a, b)
    tt = rng.uniform(-0.5, 4.0, n)
    tt[rng.random(n) < 0.2] = np.nan
    for a, b in zip(bank.sample(tt), bank.sample_numpy(tt), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("n", [1, 5])
def test_loop_tick_tracking_error_is_the_numpy_one(n: int) -> None:
    """The tick's tracking error (compiled) against the reference sampled in numpy."""
    rng = np.random.default_rng(n)
    loop = ControlLoop(range(n), LoopParams())
    pose = rng.uniform(-1.0, 1.0, (n, 3))
    loop.tick(0.0, pose, np.zeros(n), False)
    loop.set_goals(pose + [1.0, 0.5, 0.0])
    T = loop.params.period_s
    for k in range(1, 40):
        tc = np.full(n, k * T - 0.1)
        p = loop.refs.sample_numpy(tc)[0] + rng.normal(0.0, 0.01, (n, 3))
        p[rng.random(n) < 0.1] = np.nan
        res = loop.tick(k * T, np.where(np.isfinite(p), p, pose), tc, False)
        ref_then = loop.refs.sample_numpy(tc)[0]
        want = np.hypot(ref_then[:, 0] - res.measured[:, 0], ref_then[:, 1] - res.measured[:, 1])
        want[tc < loop._seg_t0 + T] = np.nan
        np.testing.assert_array_equal(res.tracking_error, want)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 8), k=st.integers(1, 6))
def test_orca_solver_kernel_is_the_numpy_one(seed: int, n: int, k: int) -> None:
    from soccer.control.orca import orca_lines, orca_lines_numpy, solve_lines, solve_lines_numpy

    rng = np.random.default_rng(seed)
    rel = rng.uniform(-0.6, 0.6, (n, k, 2))
    vel_i = rng.uniform(-1.0, 1.0, (n, 2))
    vj = rng.uniform(-1.0, 1.0, (n, k, 2))
    radius = np.full((n, k), 0.18)
    share = np.where(rng.random((n, k)) < 0.5, 0.5, 1.0)
    rel[rng.random((n, k)) < 0.3] *= 0.2  # some pairs overlap (the period's circle)
    args = (rel, vel_i[:, None, :] - vj, vel_i[:, None, :], radius, share, 2.0, 1 / 60)
    point, nrm = orca_lines(*args)
    for a, b in zip((point, nrm), orca_lines_numpy(*args), strict=True):
        np.testing.assert_allclose(a, b, **TOL)
    valid = rng.random((n, k)) < 0.8
    v_pref = rng.uniform(-1.5, 1.5, (n, 2))
    for vmax in (0.5, 1.2):
        (a, fa), (b, fb) = (solve_lines(v_pref, point, nrm, valid, vmax),
                            solve_lines_numpy(v_pref, point, nrm, valid, vmax))
        np.testing.assert_array_equal(fa, fb)
        np.testing.assert_allclose(a, b, **TOL)


def test_avoider_kernels_are_the_numpy_ones_through_a_swap() -> None:
    """Eight robots swapping sides through the middle with avoidance: every tick, the
    compiled carrot history, goal occupancy and carrot step equal their numpy statements."""
    from soccer.control.avoid import AvoidParams

    n = 8
    rng = np.random.default_rng(3)
    loop = ControlLoop(range(n), LoopParams(avoid=AvoidParams()))
    av = loop.avoider
    assert av is not None
    y = np.linspace(-0.6, 0.6, n)
    pose = np.column_stack([np.where(np.arange(n) % 2, 0.5, -0.5), y, np.zeros(n)])
    loop.tick(0.0, pose, np.zeros(n), False)
    loop.set_goals(np.column_stack([-pose[:, 0], y[::-1], np.full(n, np.pi / 2)]))
    T = loop.params.period_s
    for k in range(1, 120):
        t = k * T
        tc = np.full(n, t - 0.05)
        res = loop.tick(t, pose, tc, False)
        # the robots follow their (shaped) references, with noise
        pose = np.where(np.isfinite(res.reference), res.reference, pose)
        pose = pose + rng.normal(0.0, 0.002, pose.shape)
        tq = tc - rng.uniform(0.0, 0.3, n)
        np.testing.assert_array_equal(av.history_at(tq), avoid_numpy.history_at_numpy(av, tq))
        goal = loop.goal
        done = rng.random(n) < 0.5
        oxy = rng.uniform(-0.7, 0.7, (2, 2))
        # (as step sets them for its others: margin, excess)
        av._omargin = 0.05 + rng.uniform(0.0, 0.02, 2)
        for a, b in zip(av._occupied(goal, done, oxy),
                        avoid_numpy.occupied_numpy(av, goal, done, oxy), strict=True):
            np.testing.assert_array_equal(a, b)
        v = rng.uniform(-1.0, 1.0, (n, 2))
        v[rng.random(n) < 0.2] = 0.0
        con, hold = rng.random(n) < 0.5, rng.random(n) < 0.2
        for a, b in zip(av._unicycle(v, res.reference, con, hold),
                        avoid_numpy.unicycle_numpy(av, v, res.reference, con, hold), strict=True):
            np.testing.assert_allclose(a, b, **TOL)


@pytest.mark.parametrize("method", ["orca", "sample", "none"])
def test_avoider_step_is_the_numpy_step_tick_by_tick(method: str) -> None:
    """Eight robots swapping sides through two other robots (one of them another
    instance's moving carrot), with estimates, measured errors and a robot at rest now and
    then: every tick the compiled `Avoider.step` returns and leaves what
    `avoid_numpy.step_numpy` does from the same state (its outputs, the carrots, the error
    peaks and the history), within a few ulp (the carrot step's atan2)."""
    from soccer.control.avoid import AvoidParams

    n = 8
    rng = np.random.default_rng(5)
    loop = ControlLoop(range(n), LoopParams(avoid=AvoidParams(method=method)))
    av = loop.avoider
    assert av is not None
    real = av.step
    checked = []

    def step(*args: object, **kw: object) -> object:
        kw, args = dict(kw), args[:8]  # the loop's others (none here) replaced:
        m = 2
        kw.update(others_xy=np.array([[0.0, 0.05], [0.1, -0.3]]) + rng.normal(0, 0.05, (m, 2)),
                  others_vel=rng.uniform(-0.5, 0.5, (m, 2)), others_span=rng.uniform(0, 0.2, m),
                  others_peer=np.array([False, True]), others_moving=np.array([False, True]),
                  others_excess=np.array([np.nan, 0.02]))
        if rng.random() < 0.2:
            kw["behind"] = None
        twin = copy.deepcopy(av)
        want = avoid_numpy.step_numpy(twin, *args, **kw)  # type: ignore[arg-type]
        got = real(*args, **kw)  # type: ignore[arg-type]
        for f in ("ref_next", "ref_vel", "min_gap_m", "v_cmd"):
            np.testing.assert_allclose(getattr(got, f), getattr(want, f), **TOL)
        for f in ("active", "constrained", "blocked", "waiting"):
            np.testing.assert_array_equal(getattr(got, f), getattr(want, f))
        for f in ("xy", "heading", "speed", "error", "excess", "_omargin", "_oshare", "_ox",
                  "_ht", "_hxy"):
            np.testing.assert_allclose(getattr(av, f), getattr(twin, f), **TOL)
        np.testing.assert_array_equal(av.on_nominal, twin.on_nominal)
        assert av._head == twin._head
        checked.append(bool(got.constrained.any()))
        return got

    av.step = step  # type: ignore[method-assign]
    y = np.linspace(-0.6, 0.6, n)
    pose = np.column_stack([np.where(np.arange(n) % 2, 0.5, -0.5), y, np.zeros(n)])
    loop.tick(0.0, pose, np.zeros(n), False)
    loop.set_goals(np.column_stack([-pose[:, 0], y[::-1], np.full(n, np.pi / 2)]))
    T = loop.params.period_s
    for k in range(1, 150):
        t = k * T
        tc = np.full(n, t - 0.05)
        tc[rng.random(n) < 0.05] = np.nan  # now and then a robot without a pose: at rest
        res = loop.tick(t, pose, tc, False)
        pose = np.where(np.isfinite(res.reference), res.reference, pose)
        pose = pose + rng.normal(0.0, 0.002, pose.shape)
    assert len(checked) == 150
    assert method == "none" or sum(checked) > 20  # the neighbours changed velocities


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 8), k=st.integers(1, 8),
       overlap=st.sampled_from([0.0, 0.5, 1.0]))
def test_orca_choice_kernel_is_the_numpy_one(seed: int, n: int, k: int, overlap: float) -> None:
    """`orca_kernel.choose_kernel` (half-planes, programme, keep-right retry; the retry
    reuses what the first solve learnt of the candidates that do not depend on v_pref)
    against the numpy statements, with up to every pair overlapping (infeasible
    programmes: the least-violating candidate)."""
    from soccer.control.orca import orca_lines_numpy, rot, solve_lines_numpy
    from soccer.control.orca_kernel import choose_kernel

    rng = np.random.default_rng(seed)
    rel = rng.uniform(-0.6, 0.6, (n, k, 2))
    rel[rng.random((n, k)) < overlap] *= 0.2
    vel_i = rng.uniform(-1.0, 1.0, (n, 2))
    vj = rng.uniform(-1.0, 1.0, (n, k, 2))
    radius = rng.uniform(0.15, 0.3, (n, k))
    share = np.where(rng.random((n, k)) < 0.5, 0.5, 1.0)
    valid = rng.random((n, k)) < 0.85
    vj = np.where(valid[..., None], vj, 0.0)
    rel = np.where(valid[..., None], rel, 0.0)
    v_pref = rng.uniform(-1.5, 1.5, (n, 2))
    vmax, bias, tau, dt = 1.0, 0.35, 1.0, 1 / 60
    point, nrm = orca_lines_numpy(rel, vel_i[:, None, :] - vj, vel_i[:, None, :], radius,
                                  share, tau, dt)
    want, _ = solve_lines_numpy(v_pref, point, nrm, valid, vmax)
    hit = np.hypot(*(want - v_pref).T) > 1e-9
    want2, _ = solve_lines_numpy(rot(v_pref, -bias), point, nrm, valid, vmax)
    want = np.where(hit[:, None], want2, want)
    got = choose_kernel(v_pref, vel_i, rel, vj, radius, share, valid, tau, dt, vmax,
                        math.cos(-bias), math.sin(-bias))
    np.testing.assert_allclose(got, want, **TOL)


def _speed_passes_python(v: np.ndarray, ds: np.ndarray, accel: float) -> None:
    """The reference planner's speed passes as they were written in Python."""
    for k in range(1, len(v)):
        v[k] = min(v[k], np.sqrt(v[k - 1] ** 2 + 2 * accel * ds[k - 1]))
    for k in range(len(v) - 2, -1, -1):
        v[k] = min(v[k], np.sqrt(v[k + 1] ** 2 + 2 * accel * ds[k]))


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 3.0), min_size=2, max_size=60),
       st.lists(st.floats(0.0, 0.2), min_size=59, max_size=59), st.floats(0.01, 5.0))
def test_speed_passes_are_the_python_loops_bit_for_bit(
    vmax: list[float], ds: list[float], accel: float
) -> None:
    v = np.array(vmax)
    d = np.array(ds[: len(vmax) - 1])
    want = v.copy()
    _speed_passes_python(want, d, accel)
    kernels.speed_passes(v, d, accel)
    assert v.tobytes() == want.tobytes()
