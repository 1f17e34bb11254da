"""One control tick for every robot of an instance (pure: arrays in, arrays out, time passed in).

`ControlLoop` glues the supervisor, the reference trajectories and the controllers:
per tick it advances the state machine, (re)plans references from the measured pose
where the supervisor says so, runs ONE vectorised controller step per controller name
in use (rows of other robots are NaN and ignored), and zeroes every robot the
supervisor does not let run. The control service (soccer/control/service.py) only feeds it
poses/goals/e-stop and publishes what it returns.

Slots: robot i of the instance is row i of every array (`robot_ids[i]` is its id).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid import Avoider, AvoidParams, AvoidResult
from soccer.control.controllers import CONTROLLER_NAMES, ControlParams, make_controller
from soccer.control.reference import Trajectory, plan_reference
from soccer.control.supervisor import (
    BLOCKED,
    TRACKING,
    Decision,
    Supervisor,
    SupervisorParams,
    goal_errors,
)

FloatArray = NDArray[np.float64]
DEFAULT_CONTROLLER = "pfc-delay"


@dataclass(frozen=True)
class LoopParams:
    period_s: float = 1.0 / 60.0
    supervisor: SupervisorParams = field(default_factory=SupervisorParams)
    default_controller: str = DEFAULT_CONTROLLER
    control: ControlParams | None = None
    """Controller parameters; None -> ControlParams(period_s=period_s)."""
    avoid: AvoidParams | None = None
    """Avoidance (soccer/control/avoid.py) shaping the references; None: off."""

    def __post_init__(self) -> None:
        if not (0.0 < self.period_s <= 1.0):
            raise ValueError(f"period_s must be in (0, 1] s, got {self.period_s}")
        if self.default_controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {self.default_controller!r}; one of {CONTROLLER_NAMES}"
            )


@dataclass
class TickResult:
    """Everything one tick decided, row per robot slot."""

    t: float
    decision: Decision
    controller: list[str]
    v: FloatArray
    omega: FloatArray
    omega_left: FloatArray
    omega_right: FloatArray
    measured: FloatArray
    """(N,3) pose used (NaN rows: none)."""
    t_capture: FloatArray
    predicted: FloatArray
    compensated: FloatArray
    reference: FloatArray
    """(N,3) reference pose for t+period, Y_r(k+1) (NaN without a reference)."""
    goal: FloatArray
    error: FloatArray
    """(N,4) E_x, E_y, E_theta, E_d (NaN where the controller did not run)."""
    delay: FloatArray
    """t - t_capture, s."""
    tracking_error: FloatArray
    """|reference(t_capture) - measured| in the plane, m (NaN without reference/pose)."""
    avoid: AvoidResult | None = None
    """What avoidance did this tick (None: avoidance off)."""


class RefBank:
    """Every robot's reference, tabulated at plan time for one vectorised lookup per tick.

    `Trajectory.sample_array` is evaluated once per plan on a grid of `dt` (a quarter
    period); a tick then samples all robots with one gather + linear interpolation
    (theta unwrapped on the grid). The grid error is far below the pose noise.
    """

    def __init__(self, n: int, dt: float) -> None:
        self.n, self.dt = n, dt
        self.traj: list[Trajectory | None] = [None] * n
        self._tabs: list[tuple[FloatArray, FloatArray] | None] = [None] * n
        self._built = False

    def set(self, i: int, traj: Trajectory | None) -> None:
        self.traj[i] = traj
        if traj is None:
            self._tabs[i] = None
        else:
            k = int(math.ceil(max(traj.t_end - traj.t0, 0.0) / self.dt)) + 2
            p, v = traj.sample_array(traj.t0 + self.dt * np.arange(k))
            p[:, 2] = np.unwrap(p[:, 2])
            self._tabs[i] = (p, v)
        self._built = False

    def _build(self) -> None:
        n = self.n
        self._valid = np.array([t is not None for t in self._tabs])
        self._t0 = np.array([tr.t0 if tr is not None else 0.0 for tr in self.traj])
        self._t_end = np.array([tr.t_end if tr is not None else np.inf for tr in self.traj])
        lens = np.array([len(t[0]) if t is not None else 2 for t in self._tabs])
        self._k = lens
        self._off = np.concatenate([[0], np.cumsum(lens)[:-1]])
        pad = (np.full((2, 3), np.nan), np.zeros((2, 2)))
        tabs = [t if t is not None else pad for t in self._tabs]
        self._pose = np.concatenate([t[0] for t in tabs]) if n else np.zeros((0, 3))
        self._vel = np.concatenate([t[1] for t in tabs]) if n else np.zeros((0, 2))
        self._built = True

    def done(self, t: float) -> NDArray[np.bool_]:
        if not self._built:
            self._build()
        return self._valid & (t >= self._t_end)

    def sample(self, t: float | FloatArray) -> tuple[FloatArray, FloatArray]:
        """Poses (N,3) and (v, omega) (N,2) at time(s) t; rows without a reference: NaN / 0."""
        if not self._built:
            self._build()
        u = np.clip((np.asarray(t, dtype=float) - self._t0) / self.dt, 0.0, self._k - 1.0)
        u = np.where(np.isfinite(u), u, 0.0)
        i0 = np.minimum(np.floor(u).astype(np.int64), self._k - 2)
        f = (u - i0)[:, None]
        a = self._off + i0
        pose = self._pose[a] + f * (self._pose[a + 1] - self._pose[a])
        vel = self._vel[a] + f * (self._vel[a + 1] - self._vel[a])
        pose[:, 2] = np.angle(np.exp(1j * pose[:, 2]))
        pose[~self._valid] = np.nan
        vel[~self._valid] = 0.0
        return pose, vel


class ControlLoop:
    def __init__(self, robot_ids: Sequence[int], params: LoopParams | None = None) -> None:
        self.params = params or LoopParams()
        self.robot_ids = [int(r) for r in robot_ids]
        n = len(self.robot_ids)
        if n == 0:
            raise ValueError("no robots")
        self.slot = {rid: i for i, rid in enumerate(self.robot_ids)}
        self.supervisor = Supervisor(n, self.params.supervisor)
        self.control_params = self.params.control or ControlParams(period_s=self.params.period_s)
        self._controllers: dict[str, object] = {}
        self.goal = np.full((n, 3), np.nan)
        self.max_speed: list[float | None] = [None] * n
        self.controller_of: list[str] = [self.params.default_controller] * n
        self.has_goal = np.zeros(n, dtype=bool)
        self._new_goal = np.zeros(n, dtype=bool)
        self.refs = RefBank(n, self.params.period_s / 4.0)
        self.avoider = (
            None if self.params.avoid is None
            else Avoider(n, self.params.period_s, self.params.avoid)
        )

    def warm_up(self, t: float = 0.0) -> None:
        """Build the default controller and run the planner and a tick once, so the first
        real goal does not pay for first-call costs (imports, allocations) in its tick."""
        c: Any = self._controller(self.params.default_controller)
        plan_reference(np.zeros(3), np.array([1.0, 1.0, 1.0]), t)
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
        self.controller_of[i] = name
        self.has_goal[i] = True
        self._new_goal[i] = True

    def clear_goal(self, robot_id: int) -> None:
        i = self.slot[int(robot_id)]
        self.has_goal[i] = False
        self._new_goal[i] = False
        self.goal[i] = np.nan
        self.refs.set(i, None)

    # -- the tick ------------------------------------------------------------------------
    def _controller(self, name: str):  # type: ignore[no-untyped-def]
        c = self._controllers.get(name)
        if c is None:
            c = make_controller(name, self.n, self.control_params)
            self._controllers[name] = c
        return c

    def tick(
        self, t: float, pose: FloatArray, t_capture: FloatArray, estop: bool,
        others_xy: FloatArray | None = None, others_vel: FloatArray | None = None,
    ) -> TickResult:
        """One control period starting at wall time `t` (s).

        pose (N,3) / t_capture (N,): latest measurement per robot (NaN rows: none yet).
        others_xy / others_vel (M, 2): robots not driven by this loop, positions (m) and
        velocities (m/s) extrapolated to `t` (`soccer.control.others`); used by avoidance.
        """
        n, T = self.n, self.params.period_s
        pose = np.asarray(pose, dtype=float).reshape(n, 3)
        t_capture = np.asarray(t_capture, dtype=float).reshape(n)
        ref_done = self.refs.done(t)
        if self.avoider is not None:  # the reference has ended when the carrot is back on it
            ref_done = ref_done & self.avoider.on_nominal
        dist, head = goal_errors(pose, self.goal)
        d = self.supervisor.step(
            t, t_capture, self.has_goal, self._new_goal, ref_done, dist, head, estop
        )
        self._new_goal[:] = False
        for i in np.flatnonzero(d.replan):
            self.refs.set(int(i), self._plan(int(i), pose[i], t))
        if self.avoider is not None and d.replan.any():
            self.avoider.reset(d.replan, pose)
        if d.reset.any():
            for c in self._controllers.values():
                c.reset(d.reset)  # type: ignore[attr-defined]

        nan3 = np.full((n, 3), np.nan)
        out_v, out_w = np.zeros(n), np.zeros(n)
        out_l, out_r = np.zeros(n), np.zeros(n)
        predicted, compensated = nan3.copy(), nan3.copy()
        error = np.full((n, 4), np.nan)
        ref_next, ref_vel = self.refs.sample(t + T)
        run = d.run & (d.state == TRACKING)
        av = None
        if self.avoider is not None:
            av = self.avoider.step(
                t, self.refs.sample(t)[0], ref_next, ref_vel, run, pose, self.goal,
                self.refs.done(t + T), others_xy, others_vel,
            )
            ref_next, ref_vel = av.ref_next, av.ref_vel
        names = self.controller_of
        for name in sorted({names[i] for i in np.flatnonzero(run)}):
            rows = run & np.array([nm == name for nm in names])
            p = np.where(rows[:, None], pose, np.nan)
            out = self._controller(name).step(
                t, p, t_capture, np.where(rows[:, None], ref_next, np.nan),
                np.where(rows[:, None], ref_vel, 0.0), self.goal,
            )
            out_v[rows] = np.asarray(out.v)[rows]
            out_w[rows] = np.asarray(out.omega)[rows]
            out_l[rows] = np.asarray(out.omega_left)[rows]
            out_r[rows] = np.asarray(out.omega_right)[rows]
            predicted[rows] = np.asarray(out.predicted)[rows]
            compensated[rows] = np.asarray(out.compensated)[rows]
            error[rows] = np.asarray(out.error)[rows]
        for arr in (out_v, out_w, out_l, out_r):
            arr[~np.isfinite(arr)] = 0.0  # never send NaN to a robot

        if av is not None:
            d.state[run & av.blocked] = BLOCKED
            ref_then = self.avoider.history_at(t_capture)  # type: ignore[union-attr]
        else:
            ref_then, _ = self.refs.sample(t_capture)
        tracking_error = np.hypot(ref_then[:, 0] - pose[:, 0], ref_then[:, 1] - pose[:, 1])
        return TickResult(
            t=t,
            decision=d,
            controller=list(names),
            v=out_v,
            omega=out_w,
            omega_left=out_l,
            omega_right=out_r,
            measured=pose,
            t_capture=t_capture,
            predicted=predicted,
            compensated=compensated,
            reference=ref_next,
            goal=self.goal.copy(),
            error=error,
            delay=t - t_capture,
            tracking_error=tracking_error,
            avoid=av,
        )

    def path_ahead(
        self, res: TickResult, points: int = 12, step_s: float = 0.15
    ) -> FloatArray:
        """(N, P, 2) the reference each robot follows next (m): the reference of this tick,
        while avoiding the carrot's chosen velocity for 0.3 s, then the nominal
        reference every `step_s` (NaN rows: no reference). For telemetry and the
        dashboard."""
        t = res.t + self.params.period_s
        cols = [res.reference[:, :2]]
        av = res.avoid
        if av is not None:
            for k in (1, 2, 3):
                ahead = res.reference[:, :2] + av.v_cmd * (0.1 * k)
                cols.append(np.where(av.active[:, None], ahead, np.nan))
        for k in range(1, points + 1):
            cols.append(self.refs.sample(t + k * step_s)[0][:, :2])
        return np.stack(cols, axis=1)

    def avoid_telemetry(
        self, res: TickResult
    ) -> tuple[list[str], list[float | None], list[list[tuple[float, float]] | None]]:
        """Per robot: avoidance state, closest gap (m), the path ahead (telemetry fields)."""
        n = self.n
        av = res.avoid
        if av is None:
            return ["off"] * n, [None] * n, [None] * n
        state = np.where(av.blocked, "blocked", np.where(av.active, "avoiding", "free")).tolist()
        gaps = [(g if math.isfinite(g) else None) for g in np.round(av.min_gap_m, 4).tolist()]
        pts = np.round(self.path_ahead(res), 4)
        paths: list[list[tuple[float, float]] | None] = []
        for i in range(n):
            ok = np.isfinite(pts[i]).all(axis=1)
            paths.append([(float(x), float(y)) for x, y in pts[i][ok]] if ok.any() else None)
        return state, gaps, paths

    def _plan(self, i: int, start: FloatArray, t: float) -> Trajectory:
        ms = self.max_speed[i]
        if ms is None:
            return plan_reference(np.asarray(start, float), self.goal[i], t)
        return plan_reference(np.asarray(start, float), self.goal[i], t, max_speed=ms)
