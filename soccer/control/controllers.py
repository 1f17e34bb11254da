"""The five tracking controllers behind one step interface (see docs/control.md).

- ``pid``: the paper's baseline. PID on the error between the measured pose and its target
  point (by default the next reference point, `pid_target="goal"` uses the final goal).
- ``fuzzy``: conventional fuzzy control, Table I on E = Y_r(k+1) - Y(k) (measured pose).
- ``pfc``: the paper's predictive fuzzy controller read literally: eq. (9) one period
  ahead from the (delayed) measurement with the last command, eq. (10) compensation with
  the previous prediction, Table I with max-criterion (mean of maxima), absolute outputs.
- ``pfc-delay``: ours. Delay-aware prediction (roll the measurement forward from its
  t_capture through the commands actually sent), lateral-error correction folded into
  E_theta, reference feedforward (the fuzzy output is a correction), centroid
  defuzzification and scaled inputs.
- ``kanayama``: the classical tracking law with the same delay-aware predictor.

All controllers are vectorised over N robots; time is passed in (s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from soccer.control import law_kernels as kernels
from soccer.control.fuzzy import METHODS, TABLE_I, FuzzyController, paper_fuzzy
from soccer.control.predictor import CommandHistory, DelayAwarePredictor, compensate, predict
from soccer.control.step import Controller, ControllerBase, ControlOutput, Prepared, _c
from soccer.kernel.kinematics import (
    pose_error,
    unicycle_step,
    wrap_angle,
)
from soccer.kernel.robot import RobotParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

CONTROLLER_NAMES = ("pid", "fuzzy", "pfc", "pfc-delay", "kanayama")


@dataclass(frozen=True)
class ControlParams:
    """Controller settings. Gains were tuned on the offline experiment (docs/control.md)."""

    period_s: float = 1.0 / 60.0  # control period T (s); the camera's frame period
    robot: RobotParams = field(default_factory=RobotParams)
    history_s: float = 1.5  # longest sensor delay the delay-aware predictor covers (s)
    model_substeps: int = 1  # delay-aware model: integration sub-steps per control period
    actuation_delay_s: float = 0.0  # issue -> the wheels get it (radio hop, firmware step), s
    max_speed: float = 2.0  # |V| limit of the commands (m/s); wheels are clipped as well
    # paper-faithful fuzzy / pfc
    fuzzy_output: str = "absolute"  # "absolute" | "incremental" (V(k) = V(k-1) + fuzzy)
    heading_error: str = "tangent"  # "tangent" (theta_r - theta) | "point" (towards Y_r)
    pfc_compensation: str = "literal"  # "literal" eq. (10) | "none"
    # pfc-delay
    pfc_method: str = "centroid"  # defuzzification: "mom" | "centroid" | "weighted"
    pfc_feedforward: bool = True
    pfc_lead_s: float = 0.0  # predict (and take the reference) this much beyond t + T (s)
    pfc_ze_rule: bool = True  # add the rule (E_theta ZE, E_d ZE) -> (omega ZE, V ZE)
    pfc_lateral_gain: float = 6.0  # rad/m: E_theta += atan(k * lateral error)
    pfc_lateral_fade_mps: float = 0.1  # lateral term scaled by min(1, |v_r| / this); 0: off
    pfc_gain_theta: float = 8.0  # input scaling of E_theta before fuzzification
    pfc_gain_d: float = 1.0  # input scaling of E_d before fuzzification
    pfc_delay_aware: bool = True  # False: literal eq. (9)-(10) prediction instead
    correction_gain: float = 0.5  # delay-aware: fraction of each new innovation taken (1 = all)
    correction_gain_theta: float | None = None  # same for the heading (None: correction_gain)
    # kanayama: v = v_r cos e_th + kx e_x; omega = omega_r + v_r (ky e_y + kth sin e_th)
    kanayama_kx: float = 6.0  # 1/s
    kanayama_ky: float = 40.0  # 1/m^2
    kanayama_kth: float = 12.0  # 1/m
    # pid (measured pose, no prediction)
    pid_target: str = "reference"  # "reference" (Y_r(k+1)) | "goal"
    pid_kp_v: float = 3.0
    pid_ki_v: float = 1.0
    pid_kd_v: float = 0.1
    pid_kp_w: float = 4.0
    pid_ki_w: float = 0.5
    pid_kd_w: float = 0.1
    pid_i_limit: float = 0.3  # anti-windup clamp of each integral (m*s or rad*s)


class _FuzzyBase(ControllerBase):
    """Table I on (E_theta, E_d) with the paper's universes and max criterion."""

    def __init__(
        self, n_robots: int, params: ControlParams, history: CommandHistory | None = None
    ) -> None:
        super().__init__(n_robots, params, history)
        self.fz: FuzzyController = paper_fuzzy("mom")

    def _law(self, err, yc, ref, ref_vel, goal, ok):  # type: ignore[no-untyped-def]
        e_theta = err[:, 2]
        if self.p.heading_error == "point":
            dist = np.hypot(err[:, 0], err[:, 1])
            to_ref = wrap_angle(np.arctan2(err[:, 1], err[:, 0]) - yc[:, 2])
            e_theta = np.where(dist > 0.02, to_ref, e_theta)
        v, w = self.fz.infer(e_theta, err[:, 3])
        if self.p.fuzzy_output == "incremental":
            return self.last_v + v, self.last_omega + w
        return v, w


class FuzzyCtl(_FuzzyBase):
    name = "fuzzy"


class PfcCtl(_FuzzyBase):
    """The paper's predictive fuzzy controller, read literally."""

    name = "pfc"

    def __init__(
        self, n_robots: int, params: ControlParams, history: CommandHistory | None = None
    ) -> None:
        super().__init__(n_robots, params, history)
        self.ym_prev = np.full((n_robots, 3), np.nan)  # Y_m(k) predicted at the previous step

    def _reset_extra(self, mask: BoolArray) -> None:
        self.ym_prev[mask] = np.nan

    def _estimate(self, t, pose, t_capture, ok):  # type: ignore[no-untyped-def]
        ym_next = predict(pose, self.last_v, self.last_omega, self.p.period_s)  # eq. (9)
        ym_now = np.where(np.isfinite(self.ym_prev), self.ym_prev, pose)
        if self.p.pfc_compensation == "literal":
            yc = compensate(ym_next, pose, ym_now)  # eq. (10)
        else:
            yc = ym_next
        self.ym_prev = np.where(ok[:, None], ym_next, np.nan)
        return ym_next, yc


class _DelayAware(ControllerBase):
    def __init__(
        self, n_robots: int, params: ControlParams, history: CommandHistory | None = None
    ) -> None:
        super().__init__(n_robots, params, history)
        self.estimator = DelayAwarePredictor(
            self.history, gain=params.correction_gain, gain_theta=params.correction_gain_theta
        )

    def _reset_extra(self, mask: BoolArray) -> None:
        self.estimator.reset(mask)

    def _estimate(self, t, pose, t_capture, ok):  # type: ignore[no-untyped-def]
        y = self.estimator.predict(pose, t_capture, t + self.p.period_s + self._ahead(), ok)
        return y, y

    _lead = 0.0  # extra prediction horizon beyond t + T (s); the reference is advanced too

    def _ahead(self) -> float:
        """Horizon beyond t + T: the lead, plus the actuation delay (this command acts over
        [t + d, t + T + d), so that is where its effect is to be judged)."""
        return self._lead + self.p.actuation_delay_s

    def _target(self, ref: FloatArray, ref_vel: FloatArray) -> FloatArray:
        ahead = self._ahead()
        if ahead <= 0.0:
            return ref
        return unicycle_step(ref, ref_vel[:, 0], ref_vel[:, 1], ahead)


class PfcDelayCtl(_DelayAware):
    """Delay-aware predictive fuzzy control (ours)."""

    name = "pfc-delay"

    def __init__(
        self, n_robots: int, params: ControlParams, history: CommandHistory | None = None
    ) -> None:
        super().__init__(n_robots, params, history)
        rules = TABLE_I + ((("ZE", "ZE", "ZE", "ZE"),) if params.pfc_ze_rule else ())
        self.fz = FuzzyController(rules=rules, method=params.pfc_method)
        self._lead = params.pfc_lead_s
        self._literal = PfcCtl(n_robots, params) if not params.pfc_delay_aware else None

    def _estimate(self, t, pose, t_capture, ok):  # type: ignore[no-untyped-def]
        if self._literal is not None:
            self._literal.last_v, self._literal.last_omega = self.last_v, self.last_omega
            return self._literal._estimate(t, pose, t_capture, ok)
        return super()._estimate(t, pose, t_capture, ok)

    def command(self, prep: Prepared, ref_next: FloatArray, ref_vel: FloatArray) -> ControlOutput:
        """`ControllerBase.command` with this target and `_law`, compiled in one pass
        (`kernels.pfc_delay_command`; tests/control/test_kernels.py: the same commands)."""
        p, n, ok = self.p, self.n, prep.ok
        all_ok = bool(ok.all())
        fz = self.fz
        ok2, out, err = kernels.pfc_delay_command(
            all_ok, ok, prep.yc, _c(ref_next, (n, 3)), _c(ref_vel, (n, 2)), self._ahead(),
            p.pfc_lateral_gain, p.pfc_lateral_fade_mps, p.pfc_gain_theta, p.pfc_gain_d,
            p.pfc_feedforward, p.max_speed, p.robot.wheel_radius, p.robot.wheel_base,
            p.robot.max_wheel_speed, *fz.compiled, METHODS.index(fz.method),
            fz.v.half_range, fz.omega.half_range)
        v, w, wl, wr = out[:, 0], out[:, 1], out[:, 2], out[:, 3]
        if self._own_history:  # when it reaches the wheels
            self.history.record(prep.t + p.actuation_delay_s, out[:, 2:])
        self.last_v, self.last_omega = v, w
        ym, yc = prep.ym, prep.yc
        if not all_ok:
            nan = np.where(ok2[:, None], 0.0, np.nan)
            ym, yc, err = ym + nan, yc + nan, err + nan
        return ControlOutput(
            v=v, omega=w, omega_left=wl, omega_right=wr, predicted=ym, compensated=yc, error=err
        )

    def command_numpy(
        self, prep: Prepared, ref_next: FloatArray, ref_vel: FloatArray
    ) -> ControlOutput:
        """`command` in numpy (`ControllerBase.command` with `_law`: the reference)."""
        return ControllerBase.command(self, prep, ref_next, ref_vel)

    def _law(self, err, yc, ref, ref_vel, goal, ok):  # type: ignore[no-untyped-def]
        p = self.p
        c, s = np.cos(yc[:, 2]), np.sin(yc[:, 2])
        e_lat = -s * err[:, 0] + c * err[:, 1]
        direction = np.where(ref_vel[:, 0] < 0, -1.0, 1.0)
        if p.pfc_lateral_fade_mps > 0.0:  # at rest a heading offset cannot move it sideways
            direction = direction * np.minimum(np.abs(ref_vel[:, 0]) / p.pfc_lateral_fade_mps, 1.0)
        e_theta = wrap_angle(err[:, 2] + direction * np.arctan(p.pfc_lateral_gain * e_lat))
        dv, dw = self.fz.infer(p.pfc_gain_theta * e_theta, p.pfc_gain_d * err[:, 3])
        if p.pfc_feedforward:
            return ref_vel[:, 0] * np.cos(err[:, 2]) + dv, ref_vel[:, 1] + dw
        return dv, dw


class KanayamaCtl(_DelayAware):
    name = "kanayama"

    def _law(self, err, yc, ref, ref_vel, goal, ok):  # type: ignore[no-untyped-def]
        p = self.p
        c, s = np.cos(yc[:, 2]), np.sin(yc[:, 2])
        ex = c * err[:, 0] + s * err[:, 1]
        ey = -s * err[:, 0] + c * err[:, 1]
        vr, wr = ref_vel[:, 0], ref_vel[:, 1]
        v = vr * np.cos(err[:, 2]) + p.kanayama_kx * ex
        w = wr + vr * (p.kanayama_ky * ey + p.kanayama_kth * np.sin(err[:, 2]))
        # at rest (end of the reference) still align to the goal heading
        w = w + np.where(np.abs(vr) < 1e-3, 4.0 * err[:, 2], 0.0)
        return v, w


class PidCtl(ControllerBase):
    """Go-to-point PID on the measured pose (the paper's traditional baseline)."""

    name = "pid"

    def __init__(
        self, n_robots: int, params: ControlParams, history: CommandHistory | None = None
    ) -> None:
        super().__init__(n_robots, params, history)
        self.i_d = np.zeros(n_robots)
        self.i_a = np.zeros(n_robots)
        self.prev_d = np.full(n_robots, np.nan)
        self.prev_a = np.full(n_robots, np.nan)

    def _reset_extra(self, mask: BoolArray) -> None:
        self.i_d[mask] = 0.0
        self.i_a[mask] = 0.0
        self.prev_d[mask] = np.nan
        self.prev_a[mask] = np.nan

    def _law(self, err, yc, ref, ref_vel, goal, ok):  # type: ignore[no-untyped-def]
        p = self.p
        T = p.period_s
        target = goal if p.pid_target == "goal" else ref
        e = pose_error(target, yc)
        e_d = e[:, 3]
        rho = np.hypot(e[:, 0], e[:, 1])
        to_target = wrap_angle(np.arctan2(e[:, 1], e[:, 0]) - yc[:, 2])
        to_target = np.where(e_d < 0, wrap_angle(to_target + np.pi), to_target)  # reverse
        wgt = rho / (rho + 0.05)
        alpha = wrap_angle(wgt * to_target + (1 - wgt) * e[:, 2])
        lim = p.pid_i_limit
        self.i_d = np.where(ok, np.clip(self.i_d + e_d * T, -lim, lim), self.i_d)
        self.i_a = np.where(ok, np.clip(self.i_a + alpha * T, -lim, lim), self.i_a)
        d_d = np.where(np.isfinite(self.prev_d), (e_d - self.prev_d) / T, 0.0)
        d_a = np.where(np.isfinite(self.prev_a), wrap_angle(alpha - self.prev_a) / T, 0.0)
        self.prev_d = np.where(ok, e_d, np.nan)
        self.prev_a = np.where(ok, alpha, np.nan)
        v = p.pid_kp_v * e_d + p.pid_ki_v * self.i_d + p.pid_kd_v * d_d
        w = p.pid_kp_w * alpha + p.pid_ki_w * self.i_a + p.pid_kd_w * d_a
        return v, w


_CLASSES: dict[str, type[ControllerBase]] = {
    "pid": PidCtl,
    "fuzzy": FuzzyCtl,
    "pfc": PfcCtl,
    "pfc-delay": PfcDelayCtl,
    "kanayama": KanayamaCtl,
}


def make_controller(
    name: str, n_robots: int, params: ControlParams | None = None,
    history: CommandHistory | None = None,
) -> Controller:
    """A controller by name (one of CONTROLLER_NAMES) for n_robots robots; history: the
    caller's record of the commands sent (see ControllerBase), None: its own."""
    if name not in _CLASSES:
        raise ValueError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLER_NAMES)}")
    if n_robots < 1:
        raise ValueError("n_robots must be >= 1")
    return _CLASSES[name](n_robots, params or ControlParams(), history)
