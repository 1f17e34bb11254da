"""The step every controller shares (see soccer/control/controllers.py for the five laws).

`ControllerBase.step` = `prepare` (validate the rows, estimate Y_m(k+1), Y_c(k+1)) then
`command` (the law on a reference that an avoidance stage may have reshaped in between,
the command limits, the command recorded in the history). Vectorised over N robots; time
is passed in (s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from soccer.control import law_kernels as kernels
from soccer.control.predictor import CommandHistory
from soccer.kernel.kinematics import body_to_wheels, pose_error, wheels_to_body

if TYPE_CHECKING:
    from soccer.control.controllers import ControlParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _c(a: object, shape: tuple[int, ...]) -> FloatArray:
    """A C-contiguous float array of `shape` (what the kernels are compiled for)."""
    return np.ascontiguousarray(a, dtype=float).reshape(shape)


@dataclass
class ControlOutput:
    v: FloatArray  # (N,) m/s
    omega: FloatArray  # (N,) rad/s
    omega_left: FloatArray  # (N,) wheel rad/s, clipped
    omega_right: FloatArray  # (N,) wheel rad/s, clipped
    predicted: FloatArray  # (N, 3) Y_m(k+1)
    compensated: FloatArray  # (N, 3) Y_c(k+1)
    error: FloatArray  # (N, 4) E_x, E_y, E_theta, E_d


@dataclass
class Prepared:
    """What `prepare` found for a step, handed to `command` (rows as in `step`)."""

    t: float  # time of the step, s
    ok: BoolArray  # (N,) rows that are run
    pose: FloatArray  # (N, 3) measured pose (0 on rows not run)
    ym: FloatArray  # (N, 3) predicted Y_m(k+1)
    yc: FloatArray  # (N, 3) compensated Y_c(k+1): the estimate the law acts on
    goal: FloatArray  # (N, 3)


class Controller(Protocol):
    name: str

    def reset(self, mask: BoolArray) -> None: ...

    def prepare(
        self,
        t: float,
        pose: FloatArray,
        t_capture: FloatArray,
        ref_next: FloatArray,
        ref_vel: FloatArray,
        goal: FloatArray,
    ) -> Prepared: ...

    def command(
        self, prep: Prepared, ref_next: FloatArray, ref_vel: FloatArray
    ) -> ControlOutput: ...

    def step(
        self,
        t: float,
        pose: FloatArray,
        t_capture: FloatArray,
        ref_next: FloatArray,
        ref_vel: FloatArray,
        goal: FloatArray,
    ) -> ControlOutput: ...


class ControllerBase:
    """The step machinery every controller shares: validation, the command history, limits;
    a controller supplies `_estimate` (the pose the law acts on) and `_law`."""

    name = "base"

    def __init__(
        self, n_robots: int, params: ControlParams, history: CommandHistory | None = None
    ) -> None:
        """history: the record of the commands actually sent, kept by the caller (a
        `ControlLoop` records every command it sends, whichever controller made it; a reset
        does not forget them). None: this controller records its own commands."""
        self.n = n_robots
        self.p = params
        self._own_history = history is None
        if history is None:
            cap = int(math.ceil(params.history_s / params.period_s)) + 4
            history = CommandHistory(n_robots, cap, params.robot, params.model_substeps)
        self.history = history
        self.last_v = np.zeros(n_robots)
        self.last_omega = np.zeros(n_robots)

    # -- hooks -----------------------------------------------------------------------
    def _estimate(
        self, t: float, pose: FloatArray, t_capture: FloatArray, ok: BoolArray
    ) -> tuple[FloatArray, FloatArray]:
        """(predicted Y_m(k+1), compensated Y_c(k+1)); default: the measured pose."""
        return pose, pose

    def _law(
        self, err: FloatArray, yc: FloatArray, ref: FloatArray, ref_vel: FloatArray,
        goal: FloatArray, ok: BoolArray,
    ) -> tuple[FloatArray, FloatArray]:
        raise NotImplementedError

    def _reset_extra(self, mask: BoolArray) -> None:
        pass

    def _target(self, ref: FloatArray, ref_vel: FloatArray) -> FloatArray:
        """The reference pose the error is taken against (default Y_r(k+1) itself)."""
        return ref

    # -- interface ---------------------------------------------------------------------
    def reset(self, mask: BoolArray) -> None:
        mask = np.asarray(mask, dtype=bool)
        if self._own_history:
            self.history.reset(mask)
        # new arrays, not in place: last_v / last_omega are the arrays of a `TickResult`
        # handed out (the outbox may still be encoding it: soccer/control/outbox.py)
        self.last_v = np.where(mask, 0.0, self.last_v)
        self.last_omega = np.where(mask, 0.0, self.last_omega)
        self._reset_extra(mask)

    def step(
        self,
        t: float,
        pose: FloatArray,
        t_capture: FloatArray,
        ref_next: FloatArray,
        ref_vel: FloatArray,
        goal: FloatArray,
    ) -> ControlOutput:
        """`prepare` then `command` on the same reference."""
        prep = self.prepare(t, pose, t_capture, ref_next, ref_vel, goal)
        return self.command(prep, ref_next, ref_vel)

    def prepare(
        self,
        t: float,
        pose: FloatArray,
        t_capture: FloatArray,
        ref_next: FloatArray,
        ref_vel: FloatArray,
        goal: FloatArray,
    ) -> Prepared:
        """First half of a step: validate the rows and estimate Y_m(k+1), Y_c(k+1) (this
        updates the predictor with the measurement). Rows with a non-finite pose,
        t_capture or reference are not run (zero command, NaN estimates)."""
        n = self.n
        ok, pose, tc, gl = kernels.validate(
            float(t), _c(pose, (n, 3)), _c(t_capture, (n,)), _c(ref_next, (n, 3)),
            _c(ref_vel, (n, 2)), _c(goal, (n, 3)))
        ym, yc = self._estimate(t, pose, tc, ok)
        return Prepared(t=t, ok=ok, pose=pose, ym=ym, yc=yc, goal=gl)

    def command(self, prep: Prepared, ref_next: FloatArray, ref_vel: FloatArray) -> ControlOutput:
        """Second half of a step: the control law on the reference (N,3) / (v, omega) (N,2)
        (possibly reshaped since `prepare`, e.g. by an avoidance stage), the command limits,
        and the command recorded in the history at its actuation time."""
        n, ok, t, yc = self.n, prep.ok, prep.t, prep.yc
        ref = np.asarray(ref_next, dtype=float).reshape(n, 3)
        rv = np.asarray(ref_vel, dtype=float).reshape(n, 2)
        all_ok = bool(ok.all())
        if not all_ok:
            okc = ok[:, None]
            ok = ok & np.isfinite(ref).all(axis=1) & np.isfinite(rv).all(axis=1)
            ref = np.where(okc, ref, 0.0)
            rv = np.where(okc, rv, 0.0)
        ref = self._target(ref, rv)
        err = pose_error(ref, yc)
        v, w = self._law(err, yc, ref, rv, prep.goal, ok)
        ms = self.p.max_speed
        v = np.minimum(np.maximum(v, -ms), ms)
        if not all_ok:
            v = np.where(ok, v, 0.0)
            w = np.where(ok, w, 0.0)
        wl, wr, v, w = self._limit(v, w)
        cmd = np.empty((n, 2))
        cmd[:, 0], cmd[:, 1] = wl, wr
        if self._own_history:  # when it reaches the wheels
            self.history.record(t + self.p.actuation_delay_s, cmd)
        self.last_v, self.last_omega = v, w
        ym = prep.ym
        if not all_ok:
            nan = np.where(ok[:, None], 0.0, np.nan)
            ym, yc, err = ym + nan, yc + nan, err + nan
        return ControlOutput(
            v=v, omega=w, omega_left=wl, omega_right=wr, predicted=ym, compensated=yc, error=err
        )

    def _limit(
        self, v: FloatArray, w: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Wheel speeds for (v, w), scaled down together to the wheel limit (keeps curvature)."""
        rp = self.p.robot
        wl, wr = body_to_wheels(v, w, rp.wheel_radius, rp.wheel_base)
        peak = np.maximum(np.abs(wl), np.abs(wr))
        scale = np.where(peak > rp.max_wheel_speed, rp.max_wheel_speed / np.maximum(peak, 1e-12), 1)
        wl, wr = wl * scale, wr * scale
        v2, w2 = wheels_to_body(wl, wr, rp.wheel_radius, rp.wheel_base)
        return wl, wr, v2, w2
