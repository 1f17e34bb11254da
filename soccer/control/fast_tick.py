"""The common tick of a `ControlLoop` in one or two compiled calls (soccer/control/tick_kernel.py).

`FastTick.tick` applies when every slot runs `pfc-delay` with the delay-aware predictor
and there is no `shaper` (`FastTick.applies`); it runs the supervisor compiled and, unless
a slot replans or resets this tick, the rest of the tick too: without avoidance in one
call (`tick_kernel`), with it in two around `Avoider.step` (`prepare_kernel`,
`command_kernel`). Otherwise it returns the supervisor's `Decision` and
`ControlLoop.tick` continues on its own path from there (which is the statement of the
same step: tests/control/test_fused.py checks the two tick by tick). The arrays of a
`TickResult` are the tick's own (new each tick, as the outbox needs: soccer/control/outbox.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from soccer.control.controllers import CONTROLLER_NAMES, PfcDelayCtl
from soccer.control.fast_avoid import fused_avoid_tick
from soccer.control.fuzzy import METHODS
from soccer.control.loop_groups import avoid_step
from soccer.control.loop_types import TickResult
from soccer.control.supervisor import TRACKING, Decision
from soccer.control.tick_kernel import command_kernel, prepare_kernel, tick_kernel

if TYPE_CHECKING:
    from soccer.control.loop import ControlLoop

PFC_DELAY = CONTROLLER_NAMES.index("pfc-delay")
Others = tuple[Any, Any, Any, Any]
"""others_xy, others_vel, others_span, others_ids of `ControlLoop.tick`."""


class FastTick:
    """The compiled tick of one `ControlLoop` (its state stays the loop's)."""

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        ctl = loop._controller("pfc-delay")
        assert isinstance(ctl, PfcDelayCtl)
        self.ctl = ctl
        cp, sp, n = loop.control_params, loop.params.supervisor, loop.n
        self._period, self._ahead, self._act = cp.period_s, ctl._ahead(), cp.actuation_delay_s
        self._sv = np.array([sp.max_pose_age_s, sp.goal_tol_m, sp.goal_tol_rad,
                             sp.release_factor, sp.reapproach_m])
        self._model = np.array(loop._sent.model, dtype=float)
        es = ctl.estimator
        self._est = np.array([es.gain, es.gain_theta, es.snap_m, es.snap_rad])
        fz, r = ctl.fz, cp.robot
        w_theta, w_d, a_theta, a_d, cons, cen, w = fz.compiled
        self._law = np.array([
            ctl._ahead(), cp.pfc_lateral_gain, cp.pfc_lateral_fade_mps, cp.pfc_gain_theta,
            cp.pfc_gain_d, 1.0 if cp.pfc_feedforward else 0.0, cp.max_speed, r.wheel_radius,
            r.wheel_base, r.max_wheel_speed, w_theta, w_d, w, METHODS.index(fz.method),
            fz.v.half_range, fz.omega.half_range])
        self._fz = (a_theta, a_d, cons, cen)
        self._ones = np.ones(n, dtype=bool)
        av = loop.avoider
        self._avoid_fused = av is not None and av.p.method in ("orca", "none")
        if av is not None:  # its kernels' scalars (soccer/control/avoid_tick_kernel.py)
            self._pro = np.array(av._pro, dtype=float)
            self._orca = np.array(av._orca, dtype=float)
            self._fin = np.array(av._fin, dtype=float)
            self._orca_on = av.p.method == "orca"
        self.ticks = 0
        """Ticks run compiled to the end (the others went on in the loop's step)."""

    @staticmethod
    def applies(loop: ControlLoop) -> bool:
        """Every slot on `pfc-delay`, delay-aware, no shaper."""
        return (loop.shaper is None and loop.control_params.pfc_delay_aware
                and bool((loop.controller_k == PFC_DELAY).all()))

    def _common_args(self, t: float, pose: Any, t_capture: Any, estop: bool) -> tuple[Any, ...]:
        lp = self.loop
        rb, sv, h = lp.refs, lp.supervisor, lp._sent
        es = self.ctl.estimator
        on = self._ones if lp.avoider is None else lp.avoider.on_nominal
        t = float(t)  # (an int or numpy time: the signature compiled for a float)
        return (t, lp.params.period_s, t + self._period + self._ahead, pose, t_capture,
                bool(estop), lp.goal, lp.has_goal, lp._new_goal, on, rb._valid, rb._t0,
                rb._t_end, rb._k, rb._off, rb._pose, rb._vel, rb.dt, sv.state, sv._seen_done,
                self._sv, h.t, h.head, h.count, h.valid_from, h.fresh, h.wheels, h.cmd,
                h.odom, self._model, es.T, es.known, es.last_tc, self._est)

    def _recorded(self, run: Any, v: Any, w: Any, yc: Any) -> None:
        """The loop's state after the command: the history's ring position, the estimate."""
        lp = self.loop
        h = lp._sent
        h.head = (h.head + 1) % h.capacity
        h.count += 1
        lp._estimate = yc
        lp.last_run = run
        self.ticks += 1
        if run.any():  # (as `PfcDelayCtl.command` does when it runs)
            self.ctl.last_v, self.ctl.last_omega = v, w

    def tick(self, t: float, pose: Any, t_capture: Any, estop: bool, others: Others,
             peers: Any) -> TickResult | Decision:
        """The tick, or the supervisor's decision when the loop's own path must go on."""
        lp = self.loop
        av = lp.avoider
        if av is not None:  # its step compiled in, unless `sample` (numpy) or replaced
            if self._avoid_fused and "step" not in vars(av):
                return fused_avoid_tick(self, t, pose, t_capture, estop, others, peers)
            return self._tick_avoid(t, pose, t_capture, estop, others, peers)
        a = self._common_args(t, pose, t_capture, estop)
        (state, replan, reset, reap, common, run, zero, v, w, wl, wr, ym, yc, ref, err, behind,
         delay) = tick_kernel(*a[:3], t + self._act, *a[3:], self._law,  # type: ignore[call-arg]
                              *self._fz, lp._seg_t0)
        lp.supervisor.state = state
        if not common:
            run = state == TRACKING
            return Decision(state=state.copy(), run=run, zero=~run, replan=replan, reset=reset,
                            reapproach=reap)
        self._recorded(run, v, w, yc)
        d = Decision(state=state.copy(), run=run, zero=zero, replan=replan, reset=reset,
                     reapproach=reap)
        return TickResult(
            t=t, decision=d, controller=lp._names, v=v, omega=w, omega_left=wl,
            omega_right=wr, measured=pose, t_capture=t_capture, predicted=ym, compensated=yc,
            reference=ref, goal=lp.goal.copy(), error=err, delay=delay, tracking_error=behind)

    def _tick_avoid(self, t: float, pose: Any, t_capture: Any, estop: bool,
                    others: Others, peers: Any) -> TickResult | Decision:
        lp = self.loop
        av = lp.avoider
        assert av is not None
        h = lp._sent
        (state, replan, reset, reap, common, run, zero, ok, y, est, now, ref_next, ref_vel,
         nom_now, done_next, behind, delay) = prepare_kernel(  # type: ignore[call-arg]
            *self._common_args(t, pose, t_capture, estop), lp._seg_t0, av._ht, av._hxy)
        lp.supervisor.state = state
        if not common:
            run = state == TRACKING
            return Decision(state=state.copy(), run=run, zero=~run, replan=replan, reset=reset,
                            reapproach=reap)
        d = Decision(state=state.copy(), run=run, zero=zero, replan=replan, reset=reset,
                     reapproach=reap)
        lp.last_run = run
        res = avoid_step(lp, t, run, now, ref_next, ref_vel, est, nom_now, done_next, behind,
                             *others, peers)
        v, w, wl, wr, ym, yc, err = command_kernel(
            t + self._act, run, ok, y, res.ref_next, res.ref_vel, self._law, *self._fz, h.t,
            h.head, h.count, h.valid_from, h.fresh, h.wheels, h.cmd, h.odom, self._model,
            d.state, res.blocked)
        self._recorded(run, v, w, yc)
        return TickResult(
            t=t, decision=d, controller=lp._names, v=v, omega=w, omega_left=wl,
            omega_right=wr, measured=pose, t_capture=t_capture, predicted=ym, compensated=yc,
            reference=res.ref_next, goal=lp.goal.copy(), error=err, delay=delay,
            tracking_error=behind, avoid=res)
