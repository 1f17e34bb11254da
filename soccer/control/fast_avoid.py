"""The compiled common tick with avoidance `orca` or `none` (soccer/control/avoid_tick_kernel.py).

`fused_avoid_tick` is `FastTick`'s tick (soccer/control/fast_tick.py) when the loop's
avoider runs `orca` or `none`: `open_kernel`, numpy's argsort, `close_kernel`, with the
avoider's state (carrots, margins, history row) kept where `Avoider.step` keeps it, so the
loop's own step (and `Avoider.step`) can take over on any tick. `neighbours` is what
`ControlLoop._avoid_step` and `Avoider.step` make of the others and the peers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from soccer.control.avoid import AvoidResult
from soccer.control.avoid_tick_kernel import avoid_tick_kernel
from soccer.control.loop_types import TickResult
from soccer.control.peers import merge
from soccer.control.supervisor import TRACKING, Decision

if TYPE_CHECKING:
    from soccer.control.fast_tick import FastTick, Others

f64 = np.float64


def _c(a: Any, dtype: Any, shape: Any) -> Any:
    return np.ascontiguousarray(a, dtype=dtype).reshape(shape)


def neighbours(others: Others, peers: Any) -> tuple[Any, ...]:
    """(xy (M, 2), vel, span, peer, moving, excess) of the robots not driven by the loop,
    as `Avoider.step` gets them from `ControlLoop._avoid_step` (merged with the peers)."""
    oxy, ovel, span, ids = others
    peer = moving = excess = None
    if peers is not None:
        if oxy is not None:
            m = np.asarray(oxy).reshape(-1, 2).shape[0]
            nb = merge(ids, oxy, np.zeros((m, 2)) if ovel is None else ovel,
                       np.zeros(m) if span is None else span, peers)
        else:
            nb = merge(None, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), peers)
        oxy, ovel, span, peer, moving, excess = nb.xy, nb.vel, nb.span, nb.peer, nb.moving, \
            nb.excess
    oxy = np.zeros((0, 2)) if oxy is None else _c(oxy, f64, (-1, 2))
    m = oxy.shape[0]
    no = np.zeros(m, dtype=np.bool_)
    return (oxy, np.zeros((m, 2)) if ovel is None else _c(ovel, f64, (m, 2)),
            np.zeros(m) if span is None else _c(span, f64, m),
            no if peer is None else _c(peer, np.bool_, m),
            no if moving is None else _c(moving, np.bool_, m),
            np.zeros(m) if excess is None else _c(excess, f64, m))


def fused_avoid_tick(fast: FastTick, t: float, pose: Any, t_capture: Any, estop: bool,
                     others: Others, peers: Any) -> TickResult | Decision:
    """The tick (or, when a slot replans or resets, the supervisor's decision)."""
    lp = fast.loop
    av = lp.avoider
    assert av is not None
    av.world = lp.world
    nb = neighbours(others, peers)
    n, m = lp.n, nb[0].shape[0]
    j = av._head
    (state, dstate, replan, reset, reap, common, run, zero, behind, delay), avs, shaped, cmds = \
        avoid_tick_kernel(  # type: ignore[call-arg]
            *fast._common_args(t, pose, t_capture, estop), lp._seg_t0, av._ht, av._hxy, *nb,
            av.xy, av.heading, av.speed, av.error, av.world, fast._pro, fast._orca_on,
            min(av.p.neighbours, n + m), t + fast._act, j, fast._fin, fast._orca, fast._law,
            *fast._fz)
    lp.supervisor.state = state
    if not common:
        run = state == TRACKING
        return Decision(state=state.copy(), run=run, zero=~run, replan=replan, reset=reset,
                        reapproach=reap)
    d = Decision(state=dstate, run=run, zero=zero, replan=replan, reset=reset, reapproach=reap)
    lp.last_run = run
    av.excess, av._omargin, av._oshare, av._ox, blocked, gap = avs
    av._head = (j + 1) % len(av._ht)
    rn, rv, active, constrained, wait, v_cmd = shaped
    res = AvoidResult(ref_next=rn, ref_vel=rv, active=active, constrained=constrained,
                      blocked=blocked, min_gap_m=gap, v_cmd=v_cmd, waiting=wait)
    v, w, wl, wr, ym, yc, err = cmds
    fast._recorded(run, v, w, yc)
    return TickResult(
        t=t, decision=d, controller=lp._names, v=v, omega=w, omega_left=wl, omega_right=wr,
        measured=pose, t_capture=t_capture, predicted=ym, compensated=yc, reference=rn,
        goal=lp.goal.copy(), error=err, delay=delay, tracking_error=behind, avoid=res)

