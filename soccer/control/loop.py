"""One control tick for every robot of an instance (pure: arrays in, arrays out, time passed in).

`ControlLoop` glues the supervisor, the reference trajectories and the controllers:
per tick it advances the state machine, (re)plans references from the measured pose
where the supervisor says so, runs ONE vectorised controller step per controller name
in use (rows of other robots are NaN and ignored), and zeroes every robot the
supervisor does not let run. The control service (soccer/control/service.py) only feeds it
poses/goals/e-stop and publishes what it returns; the offline experiment
(soccer/tools/experiment.py) feeds it the simulated camera and applies its commands to the
simulated plant. Both build their parameters with `soccer.control.params.loop_params`.

Slots: robot i of the instance is row i of every array (`robot_ids[i]` is its id).
Worlds: `world[i]` says which field slot i is on. The service puts all its robots on one
field (world 0); the experiment puts every run on its own, so that whatever looks at other
robots (the avoidance stage) only sees robots of the same world.

The seam for avoidance (docs/control.md, "One loop"): each tick, after the references are
sampled (Y_r(k+1) and its (v, omega)) and every running controller has *prepared*
(validated its rows and predicted Y_c(k+1) from the delayed pose and the commands sent),
`ControlLoop.shaper` (if set) gets a `ShapeInput` and returns the reference (N,3) and
(v, omega) (N,2) the controllers then track. Without a shaper the reference is unchanged.
The built-in avoidance (`LoopParams.avoid`, soccer/control/avoid.py) sits at the same
place: it shapes the reference of every slot round the robots of its world and the
`others` passed to `tick`, sets `blocked`, and its carrots are the reference of record
(tracking error, telemetry path).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid import Avoider, AvoidParams, AvoidResult
from soccer.control.controllers import CONTROLLER_NAMES, ControlParams, make_controller
from soccer.control.fast_tick import FastTick
from soccer.control.loop_groups import avoid_step, command_groups, prepare_groups
from soccer.control.loop_types import ReferenceShaper, ShapeInput, TickResult
from soccer.control.peers import PeerView
from soccer.control.predictor import CommandHistory, rollout
from soccer.control.refbank import RefBank
from soccer.control.reference import PlannerLimits, Trajectory
from soccer.control.step import Controller
from soccer.control.supervisor import (
    BLOCKED,
    Decision,
    Supervisor,
    SupervisorParams,
    goal_errors,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
DEFAULT_CONTROLLER = "pfc-delay"


@dataclass(frozen=True)
class LoopParams:
    period_s: float = 1.0 / 60.0
    supervisor: SupervisorParams = field(default_factory=SupervisorParams)
    default_controller: str = DEFAULT_CONTROLLER
    control: ControlParams | None = None
    """Controller parameters; None -> ControlParams(period_s=period_s)."""
    planner: PlannerLimits = field(default_factory=PlannerLimits)
    """Limits of the reference trajectories (soccer.control.params takes the robot's)."""
    avoid: AvoidParams | None = None
    """Avoidance (soccer/control/avoid.py) shaping the references; None: off."""
    cmd_hold_s: float = 0.2
    """How long the robot end keeps driving on a command with no newer one: the radio
    resends it for its `stale_ms` (200 ms), then STOP. After a tick gap longer than this
    (a stalled host) the model has the robots stop there too (`CommandHistory.expire`);
    0: never."""

    def __post_init__(self) -> None:
        if not (0.0 < self.period_s <= 1.0):
            raise ValueError(f"period_s must be in (0, 1] s, got {self.period_s}")
        if not (self.cmd_hold_s >= 0.0 and math.isfinite(self.cmd_hold_s)):
            raise ValueError(f"cmd_hold_s must be finite and >= 0, got {self.cmd_hold_s}")
        if self.default_controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {self.default_controller!r}; one of {CONTROLLER_NAMES}"
            )


class ControlLoop:
    def __init__(
        self,
        robot_ids: Sequence[int],
        params: LoopParams | None = None,
        *,
        world: Sequence[int] | None = None,
        shaper: ReferenceShaper | None = None,
        fused: bool = True,
    ) -> None:
        """robot_ids: one slot per robot. world: field id per slot (default all 0).
        shaper: the avoidance stage (see the module doc), or None. fused: run the common
        tick compiled (soccer/control/fast_tick.py; False: always the step below)."""
        self.params = params or LoopParams()
        self.robot_ids = [int(r) for r in robot_ids]
        n = len(self.robot_ids)
        if n == 0:
            raise ValueError("no robots")
        self.slot = {rid: i for i, rid in enumerate(self.robot_ids)}
        self.world: IntArray = (
            np.zeros(n, dtype=np.int64) if world is None
            else np.asarray(world, dtype=np.int64).reshape(n)
        )
        self.supervisor = Supervisor(n, self.params.supervisor)
        self.control_params = self.params.control or ControlParams(period_s=self.params.period_s)
        self.shaper = shaper
        self._controllers: dict[str, Controller] = {}
        self.goal = np.full((n, 3), np.nan)
        self.max_speed: list[float | None] = [None] * n
        self._default_k = CONTROLLER_NAMES.index(self.params.default_controller)
        self.controller_k = np.full(n, self._default_k, dtype=np.int64)
        """(N,) index into CONTROLLER_NAMES of each slot's controller."""
        self._names = [self.params.default_controller] * n
        self.has_goal = np.zeros(n, dtype=bool)
        self._new_goal = np.zeros(n, dtype=bool)
        self.refs = RefBank(n, self.params.period_s / 4.0)
        self._estimate = np.full((n, 3), np.nan)  # last tick's Y_c(k+1) per slot
        cp = self.control_params
        # every command this loop sent (zeros included), whatever the controller and state:
        # a replan after a stop (stale camera, e-stop) starts where the robot is now, the
        # delayed pose rolled forward through them, not where the camera saw it
        self._sent = CommandHistory(n, int(math.ceil(cp.history_s / self.params.period_s)) + 4,
                                    cp.robot, cp.model_substeps)
        self._seg_t0 = np.full(n, -np.inf)  # when each slot's current reference began, s
        self.last_run = np.zeros(n, dtype=bool)
        """(N,) the rows whose controller ran in the last tick (their carrots move)."""
        self.avoider = (
            None if self.params.avoid is None
            else Avoider(n, self.params.period_s, self.params.avoid)
        )
        self.fused = fused
        self._fast_ok: bool | None = None  # FastTick.applies, until a goal changes it
        self._fast: FastTick | None = None

    @property
    def controller_of(self) -> list[str]:
        """Controller name per slot (kept in step with `controller_k` by the goal setters)."""
        return self._names

    def warm_up(self, t: float = 0.0) -> None:
        """Build the default controller and run the planner and a tick once, so the first
        real goal does not pay for first-call costs (imports, allocations, the kernels'
        compilation: soccer/control/warm.py) in its tick."""
        from soccer.control.warm import warm_kernels

        warm_kernels(self.params, t)
        c = self._controller(self.params.default_controller)
        self.params.planner.plan(np.zeros(3), np.array([1.0, 1.0, 1.0]), t)
        n = self.n
        z3 = np.zeros((n, 3))
        c.step(t, z3, np.full(n, t), z3, np.zeros((n, 2)), z3)
        c.reset(np.ones(n, dtype=bool))

    @property
    def n(self) -> int:
        return len(self.robot_ids)

    # -- goals -------------------------------------------------------------------------
    def set_goal(
        self,
        robot_id: int,
        pose: Sequence[float],
        max_speed: float | None = None,
        controller: str | None = None,
    ) -> None:
        """A new goal (or a replacement): the next tick plans a fresh reference."""
        i = self.slot[int(robot_id)]
        name = controller or self.params.default_controller
        if name not in CONTROLLER_NAMES:
            raise ValueError(f"unknown controller {name!r}; one of {CONTROLLER_NAMES}")
        g = np.asarray(pose, dtype=float).reshape(3)
        if not np.isfinite(g).all():
            raise ValueError(f"goal must be finite, got {g}")
        self.goal[i] = g
        self.max_speed[i] = max_speed
        self.controller_k[i] = CONTROLLER_NAMES.index(name)
        self._names = self._names.copy()  # results already handed out keep theirs
        self._names[i] = name
        self._fast_ok = None
        self.has_goal[i] = True
        self._new_goal[i] = True

    def set_goals(
        self, goals: FloatArray, controllers: Sequence[str] | None = None
    ) -> None:
        """A new goal (N,3) for every slot at once (rows in slot order), optional controller
        name per slot; same as `set_goal` per slot, without a speed limit."""
        g = np.asarray(goals, dtype=float).reshape(self.n, 3)
        if not np.isfinite(g).all():
            raise ValueError("goals must be finite")
        if controllers is not None:
            bad = sorted(set(controllers) - set(CONTROLLER_NAMES))
            if bad or len(controllers) != self.n:
                raise ValueError(f"need {self.n} controller names of {CONTROLLER_NAMES}")
            self.controller_k[:] = [CONTROLLER_NAMES.index(c) for c in controllers]
            self._names = list(controllers)
            self._fast_ok = None
        self.goal[:] = g
        self.max_speed = [None] * self.n
        self.has_goal[:] = True
        self._new_goal[:] = True

    def clear_goal(self, robot_id: int) -> None:
        i = self.slot[int(robot_id)]
        self.has_goal[i] = False
        self._new_goal[i] = False
        self.goal[i] = np.nan
        self.refs.set(i, None)

    # -- the tick ------------------------------------------------------------------------
    def _controller(self, name: str) -> Controller:
        c = self._controllers.get(name)
        if c is None:
            c = make_controller(name, self.n, self.control_params, self._sent)
            self._controllers[name] = c
        return c

    def tick(
        self, t: float, pose: FloatArray, t_capture: FloatArray, estop: bool,
        others_xy: FloatArray | None = None, others_vel: FloatArray | None = None,
        others_span: FloatArray | None = None, others_ids: IntArray | None = None,
        peers: PeerView | None = None,
    ) -> TickResult:
        """One control period starting at wall time `t` (s).

        pose (N,3) / t_capture (N,): latest measurement per robot (NaN rows: none yet).
        others_xy / others_vel (M, 2): robots not driven by this loop (world 0), positions
        (m) and velocities (m/s) extrapolated to `t` (`soccer.control.others`), and how far
        back their poses were taken (s, `others_span`), their ids (`others_ids`); used by
        avoidance. peers: the intents of other control instances' robots at `t`
        (`soccer.control.peers`): those robots are avoided as planned, reciprocally, and
        their rows of `others_*` (matched by `others_ids`) are dropped.
        """
        n = self.n
        if self._sent.expire(t, self.params.cmd_hold_s, self.params.period_s):
            # a stalled host: the robots stopped (the radio's STOP) while their references
            # ran on; plan afresh from where they stand, as for a new goal
            self._new_goal |= self.has_goal
        pose = np.ascontiguousarray(pose, dtype=float).reshape(n, 3)
        t_capture = np.ascontiguousarray(t_capture, dtype=float).reshape(n)
        others = (others_xy, others_vel, others_span, others_ids)
        fast = self._fast_tick()
        if fast is None:
            d = self._decide(t, pose, t_capture, estop)
        else:  # compiled (soccer/control/fast_tick.py); a replan or reset goes on here
            r = fast.tick(t, pose, t_capture, estop, others, peers)
            if isinstance(r, TickResult):
                return r
            d = r
        return self._step(t, d, pose, t_capture, others, peers)

    def _fast_tick(self) -> FastTick | None:
        """The compiled tick when it applies (`FastTick.applies`; `fused=False`: never)."""
        if not self.fused or self.shaper is not None:
            return None
        if self._fast_ok is None:
            self._fast_ok = FastTick.applies(self)
        if not self._fast_ok:
            return None
        if self._fast is None:
            self._fast = FastTick(self)
        return self._fast

    def _decide(self, t: float, pose: FloatArray, t_capture: FloatArray,
                estop: bool) -> Decision:
        """The supervisor's step on the goal errors and the references' ends."""
        ref_done = self.refs.done(t)
        if self.avoider is not None:  # the reference has ended when the carrot is back on it
            ref_done = ref_done & self.avoider.on_nominal
        dist, head = goal_errors(pose, self.goal)
        d = self.supervisor.step(
            t, t_capture, self.has_goal, self._new_goal, ref_done, dist, head, estop,
            self.refs.done(t_capture),
        )
        self._new_goal[:] = False
        return d

    def _step(
        self, t: float, d: Decision, pose: FloatArray, t_capture: FloatArray,
        others: tuple[FloatArray | None, FloatArray | None, FloatArray | None, IntArray | None],
        peers: PeerView | None,
    ) -> TickResult:
        """The tick after the supervisor's decision d (the statement of the compiled one)."""
        n, T = self.n, self.params.period_s
        rest = ~d.run  # run: state == TRACKING
        # where every robot is now: its delayed pose rolled forward through the commands sent
        # (for a replan's start, and for avoidance: a robot that is not driven this tick,
        # e.g. stopped by a stale camera, is an obstacle where it stopped, not where the
        # camera last saw it)
        need = d.replan.any() or (self.avoider is not None and rest.any())
        now = rollout(self._sent, pose, t_capture, t) if need else pose
        if d.replan.any():
            self._replan(t, d, pose, now)
        if d.reset.any():
            for c in self._controllers.values():
                c.reset(d.reset)

        ref_next, ref_vel = self.refs.sample(t + T)
        run = d.run  # (state == TRACKING)
        groups = prepare_groups(self, t, run, pose, t_capture, ref_next, ref_vel)
        est = np.full((n, 3), np.nan)  # Y_c(k+1) of every running row
        for rows, _, prep in groups:
            est[rows] = prep.yc[rows]
        if self.shaper is not None and groups:
            ref_next, ref_vel = self.shaper(ShapeInput(
                t=t, period_s=T, robot_ids=self.robot_ids, world=self.world, state=d.state,
                run=run, measured=pose, t_capture=t_capture, estimate=est,
                ref_next=ref_next, ref_vel=ref_vel, goal=self.goal,
            ))
        self.last_run = run
        av = None
        if self.avoider is not None:
            av, behind = self._avoid(t, run, pose, t_capture, now, ref_next, ref_vel, est,
                                     *others, peers)
            ref_next, ref_vel = av.ref_next, av.ref_vel
        out = command_groups(self, groups, ref_next, ref_vel)
        self._estimate = out[5]
        cmd = np.empty((n, 2))
        cmd[:, 0], cmd[:, 1] = out[2], out[3]
        self._sent.record(t + self.control_params.actuation_delay_s, cmd)
        if av is not None:
            d.state[run & av.blocked] = BLOCKED
        else:  # what `_avoid` gives, against the reference at t_capture, compiled
            behind = self.refs.tracking_error(t_capture, pose, self._seg_t0, T)
        return TickResult(
            t=t, decision=d, controller=self._names, v=out[0], omega=out[1],
            omega_left=out[2], omega_right=out[3], measured=pose, t_capture=t_capture,
            predicted=out[4], compensated=out[5], reference=ref_next, goal=self.goal.copy(),
            error=out[6], delay=t - t_capture, tracking_error=behind, avoid=av,
        )

    def _replan(self, t: float, d: Decision, pose: FloatArray, now: FloatArray) -> None:
        """New references for the rows `d.replan` says, from where each robot is now.

        A re-approach starts at the previous tick's estimate of this tick's pose; any other
        replan at the delayed pose rolled forward through the commands sent since (`now`;
        the same pose from rest; not the camera's old view of a robot that drove on until
        a stale camera or an e-stop stopped it), and at the forward speed those commands
        have given it (a robot resuming after a short stale blip, or given a new goal
        mid-path, is not asked to be at rest where it starts)."""
        n = self.n
        v_now = self._sent.speed_at(t)
        for i in np.flatnonzero(d.replan).tolist():
            re = bool(d.reapproach[i]) and bool(np.isfinite(self._estimate[i]).all())
            start = self._estimate[i] if re else (
                now[i] if np.isfinite(now[i]).all() else pose[i])
            self._seg_t0[i] = t
            self.refs.set(i, self._plan(i, start, t, re, 0.0 if re else float(v_now[i])))
            if self.avoider is not None:  # its carrot restarts where the reference does
                self.avoider.reset(np.arange(n) == i, np.tile(start, (n, 1)))

    def _avoid(
        self, t: float, run: NDArray[np.bool_], pose: FloatArray, t_capture: FloatArray,
        now: FloatArray, ref_next: FloatArray, ref_vel: FloatArray, est: FloatArray,
        others_xy: FloatArray | None, others_vel: FloatArray | None,
        others_span: FloatArray | None, others_ids: IntArray | None, peers: PeerView | None,
    ) -> tuple[AvoidResult, FloatArray]:
        """The avoidance step (see `tick` for the others_* and peers), and the tracking
        error against the carrots at the frames' capture times (taken before the step: its
        new entry is at t + T, after every capture)."""
        assert self.avoider is not None
        T = self.params.period_s
        then = self.avoider.history_at(t_capture)  # the carrots when the camera looked
        behind = np.hypot(then[:, 0] - pose[:, 0], then[:, 1] - pose[:, 1])
        # a frame taken before the current reference's first sample (at its start + T)
        # was not tracking it (at rest, stopped, or on a previous reference): no error
        behind[t_capture < self._seg_t0 + T] = np.nan
        av = avoid_step(self, t, run, now, ref_next, ref_vel, est, self.refs.sample(t)[0],
                        self.refs.done(t + T), behind, others_xy, others_vel, others_span,
                        others_ids, peers)
        return av, behind

    def _plan(self, i: int, start: FloatArray, t: float, turn_first: bool = False,
              v_start: float = 0.0) -> Trajectory:
        return self.params.planner.plan(
            np.asarray(start, float), self.goal[i], t, max_speed=self.max_speed[i],
            turn_first=turn_first, v_start=v_start if np.isfinite(v_start) else 0.0,
        )
