"""ControlLoop (pure): reference tabulation, controller grouping, zeroing, a closed loop."""

import math

import numpy as np
import pytest

from soccer.control.loop import ControlLoop, LoopParams
from soccer.control.refbank import RefBank
from soccer.control.reference import plan_reference
from soccer.control.supervisor import ESTOP, HOLDING, STALE, TRACKING
from soccer.kernel.robot import RobotParams, initial_state, plant_step

T = 1 / 60


def test_refbank_matches_the_trajectory():
    trajs = [
        plan_reference(np.zeros(3), np.array([2.0, 2.0, math.pi / 2]), 10.0),
        plan_reference(np.array([1.0, 0.0, math.pi]), np.array([1.0, 0.0, -math.pi / 2]), 11.0),
        None,
    ]
    bank = RefBank(3, T / 4)
    for i, tr in enumerate(trajs):
        bank.set(i, tr)
    rng = np.random.default_rng(0)
    for t in rng.uniform(9.0, 20.0, 200):
        pose, vel = bank.sample(t)
        for i, tr in enumerate(trajs[:2]):
            rp = tr.sample(t)
            assert np.hypot(*(pose[i, :2] - rp.pose[:2])) < 2e-4
            assert abs(math.remainder(pose[i, 2] - rp.pose[2], 2 * math.pi)) < 2e-3
            assert vel[i] == pytest.approx([rp.v, rp.omega], abs=0.02)
        assert np.isnan(pose[2]).all() and (vel[2] == 0).all()
    done = bank.done(trajs[0].t_end + 0.01)
    assert done[0] and not done[2]
    # per-robot times (used for reference(t_capture))
    pose, _ = bank.sample(np.array([trajs[0].t_end + 5, 0.0, 0.0]))
    assert pose[0] == pytest.approx([2.0, 2.0, math.pi / 2])
    assert pose[1] == pytest.approx([1.0, 0.0, math.pi])  # before t0: at the start


def test_controllers_per_goal_are_grouped_and_zero_states_send_zero():
    loop = ControlLoop([4, 7, 9])
    loop.set_goal(4, (1.0, 1.0, 0.0))
    loop.set_goal(7, (1.0, -1.0, 0.0), controller="kanayama")
    pose = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    t = 100.0
    for k in range(5):
        res = loop.tick(t + k * T, pose, np.full(3, t + k * T - 0.1), False)
    assert res.controller == ["pfc-delay", "kanayama", "pfc-delay"]
    assert sorted(loop._controllers) == ["kanayama", "pfc-delay"]
    assert list(res.decision.state[:2]) == [TRACKING, TRACKING]
    assert abs(res.v[0]) > 0 and abs(res.v[1]) > 0 and res.v[2] == 0.0  # robot 9: no goal
    assert np.isfinite(res.error[:2]).all() and np.isnan(res.error[2]).all()
    # stale for robot 4 only
    tc = np.array([t - 5.0, t + 5 * T - 0.1, np.nan])
    res = loop.tick(t + 5 * T, pose, tc, False)
    assert res.decision.state[0] == STALE and res.v[0] == 0 and res.omega_left[0] == 0
    assert res.decision.state[1] == TRACKING
    res = loop.tick(t + 6 * T, pose, np.full(3, t), True)
    assert (res.decision.state == ESTOP).all()
    assert not np.any([res.v, res.omega, res.omega_left, res.omega_right])


def test_warm_up_leaves_no_history_or_goal():
    loop = ControlLoop([1, 2])
    loop.warm_up(5.0)
    assert "pfc-delay" in loop._controllers and not loop.has_goal.any()
    res = loop.tick(6.0, np.zeros((2, 3)), np.full(2, 5.9), False)
    assert not res.decision.run.any() and not np.any(res.v)


def test_bad_goal_rejected():
    loop = ControlLoop([0])
    with pytest.raises(ValueError, match="unknown controller"):
        loop.set_goal(0, (1, 1, 0), controller="magic")
    with pytest.raises(ValueError, match="finite"):
        loop.set_goal(0, (1, float("nan"), 0))
    with pytest.raises(ValueError, match="period_s"):
        LoopParams(period_s=0.0)


def test_offline_closed_loop_reaches_the_goal_and_holds():
    """The paper's scenario with a 150 ms delay line, in simulated time."""
    rng = np.random.default_rng(3)
    loop = ControlLoop([0])
    params = RobotParams()
    state = initial_state(np.zeros((1, 3)))
    goal = (2.0, 2.0, math.pi / 2)
    loop.set_goal(0, goal)
    delay = 0.15
    line: list[tuple[float, np.ndarray]] = []
    pose, tc = np.full((1, 3), np.nan), np.full(1, np.nan)
    t0, states = 50.0, []
    for k in range(int(14 / T)):
        t = t0 + k * T
        line.append((t, state.pose[0] + np.r_[rng.normal(0, 0.002, 2), 0.0]))
        while line and line[0][0] + delay <= t + 1e-9:
            tc[0], pose[0] = line.pop(0)
        res = loop.tick(t, pose, tc, False)
        states.append(int(res.decision.state[0]))
        cmd = np.array([[res.omega_left[0], res.omega_right[0]]])
        for _ in range(4):
            state = plant_step(state, cmd, T / 4, params, rng)
    assert states[-1] == HOLDING
    assert math.hypot(state.pose[0, 0] - 2.0, state.pose[0, 1] - 2.0) < 0.03
    # stale only until the first pose has come through the delay line (9 ticks = 150 ms)
    first = states.index(TRACKING)
    assert set(states[:first]) == {STALE} and first <= int(delay / T) + 1
    assert STALE not in states[first:]


def _closed_loop(loop, delay, seconds, seed=3, goal=(2.0, 2.0, math.pi / 2)):
    """The paper's scenario through `loop` behind a `delay` s camera, simulated time.
    Returns (final true pose, last state, max tracking error while tracking)."""
    rng = np.random.default_rng(seed)
    params = loop.control_params.robot
    state = initial_state(np.zeros((1, 3)))
    line: list[tuple[float, np.ndarray]] = []
    pose, tc = np.full((1, 3), np.nan), np.full(1, np.nan)
    t0, errs, st = 50.0, [0.0], None
    for k in range(int(seconds / T)):
        t = t0 + k * T
        line.append((t, state.pose[0] + np.r_[rng.normal(0, 0.002, 2), rng.normal(0, 0.01)]))
        while line and line[0][0] + delay <= t + 1e-9:
            tc[0], pose[0] = line.pop(0)
        if not loop.has_goal[0] and np.isfinite(tc[0]):
            loop.set_goal(0, goal)  # after the first pose arrived, as in issue 11
        res = loop.tick(t, pose, tc, False)
        st = int(res.decision.state[0])
        if st == TRACKING and np.isfinite(res.tracking_error[0]):
            errs.append(float(res.tracking_error[0]))
        cmd = np.array([[res.omega_left[0], res.omega_right[0]]])
        for _ in range(4):
            state = plant_step(state, cmd, T / 4, params, rng)
    return state.pose[0], st, max(errs)


@pytest.mark.parametrize("delay", [0.8, 2.0])
def test_service_settings_track_at_long_delays_in_simulated_time(delay):
    """Issue 11 offline: the service's own loop parameters at SOCCER_DELAY_MS=2000 (before:
    a 1.5 s command history, 31 cm tracking error, never holding)."""
    from soccer.control.service import ControlSettings

    loop = ControlLoop([0], ControlSettings(delay_ms=delay * 1e3).loop_params())
    final, st, worst = _closed_loop(loop, delay, 14.0)
    assert st == HOLDING
    assert math.hypot(final[0] - 2.0, final[1] - 2.0) < 0.03
    assert worst < (0.03 if delay < 1.0 else 0.08)


def test_shaper_seam_sees_predictions_and_shapes_the_reference():
    """The avoidance seam: the shaper gets this tick's Y_c(k+1) and the sampled reference per
    slot with its world, and what it returns is what the controllers track."""
    seen = []

    def hold_world_1_still(inp):
        seen.append(inp)
        ref, vel = inp.ref_next.copy(), inp.ref_vel.copy()
        w1 = inp.world == 1
        ref[w1] = inp.measured[w1]  # stand where you are
        vel[w1] = 0.0
        return ref, vel

    loop = ControlLoop([0, 1], world=[0, 1], shaper=hold_world_1_still)
    loop.set_goals(np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), ["kanayama", "kanayama"])
    pose = np.zeros((2, 3))
    for k in range(30):
        res = loop.tick(10 + k * T, pose, np.full(2, 10 + k * T - 0.1), False)
    inp = seen[-1]
    assert inp.world.tolist() == [0, 1] and inp.run.all()
    assert np.isfinite(inp.estimate).all() and np.isfinite(inp.ref_next).all()
    assert res.v[0] > 0.05 and abs(res.v[1]) < 1e-9  # slot 1 tracks its shaped reference
    assert np.allclose(res.reference[1], pose[1])
    # without a shaper both drive
    plain = ControlLoop([0, 1])
    plain.set_goals(np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), ["kanayama", "kanayama"])
    for k in range(30):
        res = plain.tick(10 + k * T, pose, np.full(2, 10 + k * T - 0.1), False)
    assert (res.v > 0.05).all()


def test_refbank_many_replans_grow_and_compact_the_arena():
    """Replans append to one arena (grown, compacted); every slot keeps sampling its own
    latest trajectory."""
    rng = np.random.default_rng(5)
    bank, trajs = RefBank(4, T / 4), [None] * 4
    for step in range(80):
        i = int(rng.integers(4))
        if rng.random() < 0.15:
            trajs[i] = None
        else:
            a, b = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
            trajs[i] = plan_reference(a, b, float(step))
        bank.set(i, trajs[i])
        t = float(step) + rng.uniform(-0.5, 3.0)
        pose, _ = bank.sample(t)
        for j, tr in enumerate(trajs):
            if tr is None:
                assert np.isnan(pose[j]).all()
            else:
                assert np.hypot(*(pose[j, :2] - tr.sample(t).pose[:2])) < 3e-4
    assert bank._used <= 2 * (int(bank._k[bank._valid].sum()) + 2) + 4 * 2000


def test_refbank_replanning_one_slot_into_a_compaction_keeps_every_table():
    """A slot replanned (stale <-> tracking cycles under load) with a longer trajectory
    just when the arena compacts: the compaction must not copy the slot's old table with
    the new length. It did: the live control process died with 'could not broadcast input
    array from shape (168,3) into shape (211,3)' (issue 12, the two-instance stall)."""
    rng = np.random.default_rng(3)
    bank, trajs = RefBank(3, T / 4), [None] * 3
    for step in range(300):
        i = int(rng.integers(3))
        a = rng.uniform(-1, 1, 3)
        b = a + np.r_[rng.uniform(-2, 2, 2), 0.0]  # lengths vary: short and long tables
        trajs[i] = plan_reference(a, b, float(step))
        bank.set(i, trajs[i])
        t = float(step) + rng.uniform(0.0, 2.0)
        pose, _ = bank.sample(t)
        for j, tr in enumerate(trajs):
            if tr is not None:
                assert np.hypot(*(pose[j, :2] - tr.sample(t).pose[:2])) < 3e-4, (step, j)


def _paper_run(delay_s: float, seed: int, **loop_changes: float):
    """The paper's scenario for one robot as the experiment runs it: (scenario, loop
    parameters (with `loop_changes`), the loop with its goal set, rng, camera, plant)."""
    from dataclasses import replace

    from soccer.simbot.sensor import SensorModel
    from soccer.tools.experiment import Scenario, experiment_params

    sc = Scenario(controllers=("pfc-delay",), delays_s=(delay_s,), seeds=1)
    lp = replace(experiment_params(sc, None, delay_s), **loop_changes)
    loop = ControlLoop([0], lp)
    loop.set_goals(np.array([[2.0, 2.0, math.pi / 2]]), ["pfc-delay"])
    rng = np.random.default_rng(seed)
    sensor = SensorModel(60.0, np.array([delay_s]), 0.002, 0.01, rng,
                         capacity=int((delay_s + 0.5) * 500) + 16)
    return sc, lp, loop, rng, sensor, initial_state(np.zeros((1, 3)))


def _dropout_run(delay_s: float, t_drop: float, gap_s: float, seed: int = 1):
    """The experiment's loop and plant with the camera frozen for gap_s from t_drop (the last
    frame held, as when frames stop arriving): per tick (state, tracking error), the final
    true pose, and for every replan after the first (true pose, reference start pose, true
    forward speed m/s, the reference's speed at its start m/s)."""
    from soccer.kernel.robot import body_velocity

    sc, lp, loop, rng, sensor, plant = _paper_run(delay_s, seed)
    T, sub = lp.period_s, 8
    rows, starts, last = [], [], None
    for k in range(int(round(14.0 / T))):
        t = k * T
        sensor.record(t, plant.pose)
        meas, tcap, _ = sensor.read(t)
        if t_drop <= t < t_drop + gap_s and last is not None:
            meas, tcap = last
        last = (meas, tcap)
        res = loop.tick(t, meas, tcap, False)
        if res.decision.replan[0] and k > 0:
            ref_pose, ref_vel = loop.refs.sample(t)
            v_true = float(body_velocity(plant, sc.robot)[0][0])
            starts.append((plant.pose[0].copy(), ref_pose[0].copy(), v_true, float(ref_vel[0, 0])))
        rows.append((int(res.decision.state[0]), float(res.tracking_error[0])))
        cmd = np.stack([res.omega_left, res.omega_right], axis=1)
        for j in range(sub):
            plant = plant_step(plant, cmd, T / sub, sc.robot, rng)
            if j < sub - 1:
                sensor.record(t + (j + 1) * T / sub, plant.pose)
    return rows, plant.pose[0], starts


@pytest.mark.parametrize(("delay_s", "t_drop", "gap_s"),
                         [(2.0, 4.0, 0.4), (2.0, 4.0, 1.0), (0.8, 3.0, 0.4), (0.15, 2.0, 0.5)])
def test_a_camera_dropout_mid_path_restarts_from_where_the_robot_is(delay_s, t_drop, gap_s):
    """The camera stops for longer than the staleness margin while the robot drives: the
    robot stops (stale), and when frames come back its new reference starts where the robot
    is (the delayed pose rolled through the commands sent, zeros included), not where the
    camera last saw it, delay seconds back; it tracks on within a few cm and arrives.
    Before: at 2 s the replan started from the 2 s old pose, 90 cm behind (CI saw 47.8 cm
    live, tests/control/test_long_delay.py)."""
    rows, final, starts = _dropout_run(delay_s, t_drop, gap_s)
    states = [s for s, _ in rows]
    assert STALE in states  # the dropout was long enough to stop it
    assert len(starts) == 1, starts
    true_at, ref_start, _, _ = starts[0]
    assert math.hypot(*(true_at[:2] - ref_start[:2])) <= 0.02, (true_at, ref_start)
    err = [e for s, e in rows if s == TRACKING and math.isfinite(e)]
    assert max(err) <= 0.04, max(err)
    assert math.hypot(final[0] - 2.0, final[1] - 2.0) <= 0.02, final


@pytest.mark.parametrize(("delay_s", "t_drop"), [(0.8, 3.0), (2.0, 4.0), (0.15, 2.0)])
def test_a_short_stale_blip_resumes_at_the_speed_the_robot_still_has(delay_s, t_drop):
    """A camera hiccup just over the staleness margin (0.3 s) mid-path: the robot is
    stopped, but only briefly, and is still rolling when frames come back. The new
    reference starts at the model's speed of the robot then (not at rest), so the robot
    goes on instead of being asked to have stopped where it starts. Before, the reference
    started at 0 m/s with the robot at 0.33-0.60 m/s; max tracking error 4.89 / 2.26 / 4.61 cm
    (0.8 / 2 / 0.15 s delay), now 1.28 / 1.77 / 0.85 cm; live at 0.8 s with the camera
    thread stalled 0.3 s three times, 5.06 -> 2.14 cm."""
    rows, final, starts = _dropout_run(delay_s, t_drop, 0.3)
    assert STALE in [s for s, _ in rows]
    assert len(starts) == 1, starts
    true_at, ref_start, v_true, v_ref = starts[0]
    assert v_true > 0.05, v_true  # it was still moving at the restart
    assert abs(v_ref - v_true) <= 0.02, (v_ref, v_true)
    assert math.hypot(*(true_at[:2] - ref_start[:2])) <= 0.02, (true_at, ref_start)
    err = [e for s, e in rows if s == TRACKING and math.isfinite(e)]
    assert max(err) <= 0.02, max(err)
    assert math.hypot(final[0] - 2.0, final[1] - 2.0) <= 0.02, final


def _stall_run(delay_s: float, t_stall: float, stall_s: float, hold_s: float, seed: int = 2):
    """The experiment's loop and plant with the control host stalled (no tick) for stall_s
    from t_stall; the robot end as radio and firmware behave: the last command for hold_s
    (the radio resends it), then STOP (the plant's zero command: its acceleration limit is
    the firmware's ramp). The camera goes on. Returns per tick after the stall (state,
    tracking error), the first such tick's |Y_c(k+1) - true pose at t + T| and the final
    true pose."""
    sc, lp, loop, rng, sensor, plant = _paper_run(delay_s, seed, cmd_hold_s=hold_s)
    T, sub = lp.period_s, 8
    rows, first_err, cmd, t_cmd = [], None, np.zeros((1, 2)), 0.0
    for k in range(int(round(14.0 / T))):
        t = k * T
        stalled = t_stall <= t < t_stall + stall_s
        if not stalled:
            sensor.record(t, plant.pose)
            meas, tcap, _ = sensor.read(t)
            res = loop.tick(t, meas, tcap, False)
            cmd, t_cmd = np.stack([res.omega_left, res.omega_right], axis=1), t
            if t >= t_stall + stall_s:
                rows.append((int(res.decision.state[0]), float(res.tracking_error[0])))
        for j in range(sub):
            tj = t + j * T / sub
            if stalled and j == 0:
                sensor.record(tj, plant.pose)
            # the robot end holds 0.2 s whatever the loop's cmd_hold_s (0: it does not know)
            wheels = cmd if tj < t_cmd + 0.2 + 1e-9 else 0 * cmd
            plant = plant_step(plant, wheels, T / sub, sc.robot, rng)
            if j < sub - 1 and not stalled:
                sensor.record(t + (j + 1) * T / sub, plant.pose)
        if not stalled and t >= t_stall + stall_s and first_err is None:
            first_err = math.hypot(*(res.compensated[0, :2] - plant.pose[0, :2]))
    return rows, first_err, plant.pose[0]


@pytest.mark.parametrize("delay_s", [0.15, 0.8])
def test_a_stalled_host_replans_from_where_the_robots_stopped(delay_s):
    """The control host stalls 0.6 s mid-path: the radio holds the last command 0.2 s,
    then STOP, and the robot stands while its reference runs on. The loop notices the gap
    (`CommandHistory.expire`), has the model stop the robot there too and plans afresh from
    where it stands: its estimate right after the stall is within a centimetre and it
    tracks on. Without (`cmd_hold_s=0`), the model has the robot rolled on along its
    reference, a reference 20-30 cm ahead of a robot it believes on it."""
    rows, first, final = _stall_run(delay_s, 2.0, 0.6, 0.2)
    _, first_old, _ = _stall_run(delay_s, 2.0, 0.6, 0.0)
    assert first is not None and first <= 0.01, first
    assert first_old is not None and first_old >= 0.05, first_old
    err = [e for s, e in rows if s == TRACKING and math.isfinite(e)]
    assert max(err) <= 0.03, max(err)
    assert math.hypot(final[0] - 2.0, final[1] - 2.0) <= 0.02, final
