"""The one function that turns settings and the robot model into the loop's parameters.

The control service (`ControlSettings.loop_params`, soccer/control/service.py), the offline
experiment (soccer/tools/experiment.py) and the benches (soccer/tools/bench/) all call
`loop_params`, so what is measured offline is what runs live (docs/control.md, "One loop").
It derives, from one set of inputs:

- the supervisor's thresholds (expected delay, staleness, holding tolerance);
- the controllers' parameters: the control period, the robot model the delay-aware
  predictor integrates, the actuation delay, and a command history long enough for the
  oldest pose the supervisor still accepts (`history_s`);
- the planner's limits: the reference speed/acceleration and the robot's own wheel rim
  speed and wheel base.

Pure: numbers in, a frozen `LoopParams` out.
"""

from __future__ import annotations

import math
from dataclasses import replace

from soccer.control.avoid import AvoidParams
from soccer.control.controllers import ControlParams
from soccer.control.loop import DEFAULT_CONTROLLER, LoopParams
from soccer.control.reference import DEFAULT_MAX_ACCEL, DEFAULT_MAX_SPEED, PlannerLimits
from soccer.control.supervisor import SupervisorParams
from soccer.kernel.robot import RobotParams


def history_for(max_pose_age_s: float, period_s: float, base_s: float = 1.5) -> float:
    """Command history (s) the delay-aware predictor needs: at least `base_s`, and enough to
    roll the oldest pose the supervisor still accepts (`max_pose_age_s`) forward, plus two
    periods (the newest command and the frame period)."""
    return max(base_s, max_pose_age_s + 2.0 * period_s)


LONG_DELAY_S = 1.0
"""Above this expected camera delay (s) the loop slows the reference and the heading
correction (docs/control.md, "Long delays")."""


def delay_speed_cap(expected_delay_s: float, speed_mps: float = DEFAULT_MAX_SPEED) -> float:
    """Reference speed limit (m/s) for a camera delay d (s).

    What no controller can correct is the slip drift since the newest frame was exposed; its
    sideways part grows like v^2 d^1.5 (a heading random walk, rate ~ v, turned into
    position over the distance v d). Above `LONG_DELAY_S` the speed falls so that this
    stays at its value at `LONG_DELAY_S`: v = speed (LONG_DELAY_S / d)^0.75 (0.48 m/s at
    2 s for 0.8 m/s). No cap (inf) up to `LONG_DELAY_S`."""
    if expected_delay_s <= LONG_DELAY_S:
        return float("inf")
    return speed_mps * (LONG_DELAY_S / expected_delay_s) ** 0.75


def delay_heading_gain(expected_delay_s: float, gain: float) -> float:
    """Heading correction gain of the delay-aware predictor for a camera delay d (s).

    A heading error in the estimate at the capture time becomes a sideways error of
    distance-travelled-since times that error, so at long delays frame noise in the heading
    (0.01 rad) is worth averaging over more frames: above `LONG_DELAY_S` the gain falls as
    gain (LONG_DELAY_S / d)^2 (0.125 at 2 s for 0.5). Measured: docs/control.md."""
    if expected_delay_s <= LONG_DELAY_S:
        return gain
    return gain * (LONG_DELAY_S / expected_delay_s) ** 2


def loop_params(
    robot: RobotParams | None = None,
    *,
    period_s: float = 1.0 / 60.0,
    expected_delay_s: float = 0.15,
    stale_age_s: float = 0.25,
    goal_tol_m: float = 0.03,
    goal_tol_rad: float = math.radians(10.0),
    controller: str = DEFAULT_CONTROLLER,
    actuation_delay_s: float = 0.0,
    ref_max_speed: float = DEFAULT_MAX_SPEED,
    ref_max_accel: float = DEFAULT_MAX_ACCEL,
    control: ControlParams | None = None,
    slow_down: bool = True,
    reapproach_m: float = 0.02,
    avoid: AvoidParams | None = None,
    cmd_hold_s: float = 0.2,
) -> LoopParams:
    """LoopParams for a robot model and the service's settings (SI units).

    expected_delay_s: the expected sensor delay (capture -> pose here), s. `control`:
    controller gains to start from (default `ControlParams()`); its period, robot,
    actuation delay and history are set here (and, at long delays, its heading correction
    gain unless given). slow_down: cap the reference speed at long delays
    (`delay_speed_cap`). reapproach_m: see SupervisorParams. `avoid`: the avoidance stage
    (soccer/control/avoid.py), None: off. cmd_hold_s: how long the robot end keeps driving
    on a command with no newer one (the radio's `stale_ms`; `LoopParams.cmd_hold_s`).
    Raises ValueError on inconsistent values.
    """
    robot = robot or RobotParams()
    if not 0.0 <= actuation_delay_s < period_s:
        raise ValueError(
            f"actuation delay must be in [0, period) = [0, {period_s * 1e3:g}) ms, "
            f"got {actuation_delay_s * 1e3:g} ms"
        )
    sup = SupervisorParams(
        expected_delay_s=expected_delay_s,
        stale_age_s=stale_age_s,
        goal_tol_m=goal_tol_m,
        goal_tol_rad=goal_tol_rad,
        reapproach_m=reapproach_m,
    )
    base = control or ControlParams()
    gain_theta = base.correction_gain_theta  # an explicit value is kept
    if gain_theta is None:
        gain_theta = delay_heading_gain(expected_delay_s, base.correction_gain)
    cp = replace(
        base,
        correction_gain_theta=gain_theta,
        period_s=period_s,
        robot=robot,
        actuation_delay_s=actuation_delay_s,
        history_s=history_for(sup.max_pose_age_s, period_s, base.history_s),
    )
    cap = delay_speed_cap(expected_delay_s, ref_max_speed) if slow_down else float("inf")
    planner = PlannerLimits(
        max_speed=min(ref_max_speed, cap),
        speed_cap=cap,
        max_accel=ref_max_accel,
        wheel_rim_speed=robot.max_speed,
        wheel_base=robot.wheel_base,
    )
    return LoopParams(
        period_s=period_s,
        supervisor=sup,
        default_controller=controller,
        control=cp,
        planner=planner,
        avoid=avoid,
        cmd_hold_s=cmd_hold_s,
    )
