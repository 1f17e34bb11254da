"""The compiled tick (soccer/control/fast_tick.py, tick_kernel.py) is the loop's own step.

Two `ControlLoop`s, one with `fused=False` (the statement: supervisor, `_prepare`,
avoidance, `_command` in soccer/control/loop.py), get the same poses, goals and e-stops
every tick of a long seeded scenario: new goals mid-path (replans), goals at the robot
(holding), goals cleared, a stale camera, missing and NaN pose rows, e-stops, now and then
a slot on another controller (the fused loop falls back), robots not driven by the loop
(avoidance), an actuation delay. Every `TickResult` field and the state the next tick
starts from (supervisor, command history, predictor, avoider carrots) must be equal,
bit for bit, and most ticks must have been compiled ones.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import numpy as np
import pytest

from soccer.control.avoid import AvoidParams, AvoidResult
from soccer.control.loop import ControlLoop
from soccer.control.params import loop_params
from soccer.control.supervisor import Decision


def _same(a: Any, b: Any, what: str) -> None:
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, what
        if a.dtype.kind == "f":  # bit for bit, NaN where NaN (signed zeros too)
            assert np.array_equal(np.signbit(a), np.signbit(b)), what
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), what
    elif isinstance(a, (Decision, AvoidResult)):
        for f in fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{what}.{f.name}")
    else:
        assert a == b, what


def _same_state(a: ControlLoop, b: ControlLoop) -> None:
    _same(a.supervisor.state, b.supervisor.state, "supervisor.state")
    _same(a.supervisor._seen_done, b.supervisor._seen_done, "supervisor._seen_done")
    ha, hb = a._sent, b._sent
    assert (ha.head, ha.count) == (hb.head, hb.count)
    for f in ("t", "cmd", "wheels", "odom", "valid_from", "fresh"):
        _same(getattr(ha, f), getattr(hb, f), f"history.{f}")
    if "pfc-delay" in b._controllers:  # (the plain loop builds it when a row first runs)
        ea = a._controllers["pfc-delay"].estimator  # type: ignore[attr-defined]
        eb = b._controllers["pfc-delay"].estimator  # type: ignore[attr-defined]
        for f in ("T", "known", "last_tc"):
            _same(getattr(ea, f), getattr(eb, f), f"estimator.{f}")
    _same(a._estimate, b._estimate, "_estimate")
    _same(a.last_run, b.last_run, "last_run")
    if a.avoider is not None and b.avoider is not None:
        for f in ("xy", "heading", "speed", "on_nominal", "error", "excess", "_hxy", "_ht"):
            _same(getattr(a.avoider, f), getattr(b.avoider, f), f"avoider.{f}")


def _others(rng: np.random.Generator, t: float) -> tuple[Any, ...]:
    m = int(rng.integers(0, 4))
    xy = rng.uniform(-1.0, 3.0, (m, 2))
    return (xy, rng.uniform(-0.5, 0.5, (m, 2)), rng.uniform(0.0, 0.2, m),
            np.arange(100, 100 + m, dtype=np.int64))


def _events(rng: np.random.Generator, loops: list[ControlLoop], n: int, k: int,
            ticks: int, pose: np.ndarray) -> None:
    """Goal changes of tick k, the same for every loop (one draw each, shared)."""
    ids = loops[0].robot_ids
    if k % 197 == 5 and n <= 100:  # every slot a fresh goal
        goals = np.column_stack([rng.uniform(-1, 3, n), rng.uniform(-1, 3, n),
                                 rng.uniform(-3, 3, n)])
        for lp in loops:
            lp.set_goals(goals)
    if rng.random() < 0.03:  # a new goal mid-path, or at the robot's pose: holding
        i = int(rng.integers(n))
        near = rng.random() < 0.3
        base = pose[i] if np.isfinite(pose[i]).all() else np.zeros(3)
        g = base + (rng.normal(0, 0.005, 3) if near else rng.uniform(-1.5, 1.5, 3))
        speed = 0.4 if rng.random() < 0.3 else None
        for lp in loops:
            lp.set_goal(ids[i], g, speed)
    if k in (ticks // 3, ticks // 3 + max(2, ticks // 20)):  # a slot on another controller a while
        ctl = "kanayama" if k == ticks // 3 else "pfc-delay"  # (the fused loop falls back)
        for lp in loops:
            lp.set_goal(ids[-1], pose[-1] + [0.3, 0.2, 0.5], None, ctl)
    if rng.random() < 0.004:
        i = int(rng.integers(n))
        for lp in loops:
            lp.clear_goal(ids[i])


def _run(n: int, ticks: int, avoid: str | None, seed: int, act_s: float = 0.0,
         swap: bool = False) -> int:
    """Ticks the fused loop ran compiled; swap: robots in two mirrored rows change sides
    (equal distances between carrots: the neighbours' order)."""
    lp = loop_params(expected_delay_s=0.15, actuation_delay_s=act_s)
    if avoid is not None:
        lp = replace(lp, avoid=AvoidParams(method=avoid))
    fused, plain = ControlLoop(range(n), lp), ControlLoop(range(n), lp, fused=False)
    loops = [fused, plain]
    rng = np.random.default_rng(seed)
    T, delay = lp.period_s, 0.15
    start = np.column_stack([rng.uniform(0, 2, n), rng.uniform(0, 2, n), rng.uniform(-3, 3, n)])
    pose = start.copy()
    goals = start + np.column_stack([rng.uniform(-1, 1, (n, 2)), np.zeros(n)])
    if swap:
        y = np.linspace(-0.6, 0.6, n)
        start = np.column_stack([np.where(np.arange(n) % 2, 0.5, -0.5), y, np.zeros(n)])
        pose, goals = start.copy(), np.column_stack([-start[:, 0], y[::-1], np.full(n, 1.5)])
    stale_until, estop_until = -1, -1
    compiled = 0
    for k in range(ticks):
        t = 100.0 + k * T
        if k == 3:  # (three ticks without goals first: a fresh command history)
            for lp_ in loops:
                lp_.set_goals(goals)
        if not swap:
            _events(rng, loops, n, k, ticks, pose)
        tc = np.full(n, t - delay)
        if rng.random() < 0.005:
            stale_until = k + int(rng.integers(5, 40))
        if k < stale_until:  # the camera stops for some robots
            tc[: max(1, n // 3)] = t - delay - (k - stale_until + 40) * T
        tc[rng.random(n) < 0.05] -= 0.1  # late frames (still fresh)
        meas = pose + rng.normal(0, 0.002, (n, 3))
        if rng.random() < 0.03:  # no pose: a NaN row (stale if the robot has a goal)
            i = int(rng.integers(n))
            tc[i], meas[i] = np.nan, np.nan
        if rng.random() < 0.01:  # a pose without a capture time
            tc[int(rng.integers(n))] = np.nan
        meas[~np.asarray([lp_.has_goal for lp_ in loops]).any(axis=0)] = np.nan  # idle rows
        if rng.random() < 0.005:
            estop_until = k + int(rng.integers(3, 30))
        estop = k < estop_until
        others = _others(rng, t) if avoid is not None else (None, None, None, None)
        before = fused._fast.ticks if fused._fast is not None else 0
        got = fused.tick(t, meas, tc, estop, *others)
        want = plain.tick(t, meas, tc, estop, *others)
        compiled += (fused._fast.ticks if fused._fast is not None else 0) - before
        for f in fields(got):
            _same(getattr(got, f.name), getattr(want, f.name), f"tick {k}: {f.name}")
        _same_state(fused, plain)
        # the plant: the robot moves as commanded (exact arcs), one period
        v, w = want.v, want.omega
        th = pose[:, 2] + 0.5 * w * T
        pose = pose + np.column_stack([v * T * np.cos(th), v * T * np.sin(th), w * T])
    return compiled


@pytest.mark.parametrize(("n", "ticks", "avoid"), [
    (1, 900, None), (22, 700, None), (1000, 60, None),
    (1, 500, "orca"), (22, 500, "orca"), (22, 300, "sample"), (22, 300, "none"),
    (1000, 30, "orca"),
])
def test_fused_tick_is_the_loop_step_tick_by_tick(n: int, ticks: int, avoid: str | None) -> None:
    compiled = _run(n, ticks, avoid, seed=n + ticks)
    assert compiled > ticks // 2  # the compiled tick ran (the rest fell back)


@pytest.mark.parametrize("avoid", ["orca", "none"])
def test_fused_tick_through_a_mirror_swap(avoid: str) -> None:
    assert _run(8, 300, avoid, seed=8, swap=True) > 150


def test_fused_tick_with_an_actuation_delay() -> None:
    assert _run(5, 400, None, seed=3, act_s=0.01) > 200
    assert _run(5, 300, "orca", seed=4, act_s=0.01) > 150


def test_warm_up_compiles_the_fused_tick() -> None:
    """After `warm_kernels` (its loops run with and without avoidance) no compiled tick
    adds a signature: no tick of the service pays for a compilation."""
    from soccer.control import avoid_tick_kernel, tick_kernel
    from soccer.control.warm import warm_kernels

    kernels = (tick_kernel.tick_kernel, avoid_tick_kernel.avoid_tick_kernel)
    lp = loop_params()
    warm_kernels(lp)
    before = [len(k.signatures) for k in kernels]
    assert all(before)
    assert _run(3, 60, None, seed=1) > 30 and _run(3, 60, "orca", seed=2) > 30
    assert [len(k.signatures) for k in kernels] == before


def test_a_reset_leaves_the_results_handed_out_alone() -> None:
    """A controller reset (a robot going stale) replaces its last commands: it does not
    zero, in place, the `v` / `omega` of a `TickResult` the outbox may still encode."""
    loop = ControlLoop([0, 1], loop_params())
    loop.set_goals(np.array([[1.0, 0.5, 0.0], [1.0, -0.5, 0.0]]))
    T = loop.params.period_s
    res = None
    for k in range(10):
        t = 100.0 + k * T
        res = loop.tick(t, np.zeros((2, 3)), np.full(2, t - 0.15), False)
    assert res is not None and (res.v != 0).all()
    v, w = res.v.copy(), res.omega.copy()
    t = 100.0 + 10 * T
    later = loop.tick(t, np.zeros((2, 3)), np.array([t - 0.15, np.nan]), False)  # 1: stale
    assert later.decision.reset[1]
    np.testing.assert_array_equal(res.v, v)
    np.testing.assert_array_equal(res.omega, w)
