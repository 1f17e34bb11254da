"""Pure model of the differential-drive soccer robot (the simulated plant).

Shared by the offline experiment and the live simulator. No clocks, no I/O: the caller
passes dt and a seeded numpy Generator. Defaults follow docs/architecture.md §6.

Per step, for each robot:
1. the commanded wheel speeds are clipped to +-max_wheel_speed (NaN commands mean 0);
2. the actual wheel speeds follow a first-order lag (time constant motor_tau) towards
   the command, exactly discretised, and their change is limited by max_accel (rim
   acceleration, m/s^2, i.e. max_accel / wheel_radius rad/s^2);
3. slip: the ground speed of each wheel is its angular speed times r times (1 + e) with e
   white Gaussian noise, independent per wheel and step. `slip` is the std of e for a
   1 ms step (`SLIP_REF_DT_S`); for another dt, e has
   std slip * sqrt(SLIP_REF_DT_S / dt), so the statistics of the resulting pose error do
   not depend on the integration step (docs/control.md shows the effect of stronger slip);
4. the pose moves along the exact arc of eq. (9) with the mean ground speeds of the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.kernel.kinematics import (
    WHEEL_BASE_M,
    WHEEL_RADIUS_M,
    unicycle_step,
    wheels_to_body,
)

SLIP_REF_DT_S = 0.001


@dataclass(frozen=True)
class RobotParams:
    wheel_radius: float = WHEEL_RADIUS_M  # m
    wheel_base: float = WHEEL_BASE_M  # m, distance between the wheels
    max_wheel_speed: float = 100.0  # rad/s (2 m/s at the rim)
    max_accel: float = 3.0  # m/s^2 at the wheel rim
    motor_tau: float = 0.03  # s, first-order motor lag
    slip: float = 0.03  # relative std of wheel ground speed (per 1 ms step, see module doc)

    @property
    def max_speed(self) -> float:
        """Top forward speed (m/s) the wheels allow."""
        return self.max_wheel_speed * self.wheel_radius


@dataclass
class PlantState:
    pose: NDArray[np.float64]  # (N, 3) x, y (m), theta (rad)
    wheels: NDArray[np.float64]  # (N, 2) actual (left, right) wheel speeds, rad/s


def initial_state(poses: ArrayLike) -> PlantState:
    """Robots at `poses` (N, 3), wheels at rest."""
    p = np.array(poses, dtype=float).reshape(-1, 3)
    return PlantState(pose=p, wheels=np.zeros((p.shape[0], 2)))


def wheel_response(
    wheels: NDArray[np.float64],
    cmd: NDArray[np.float64],
    dt: float | NDArray[np.float64],
    params: RobotParams,
) -> NDArray[np.float64]:
    """Deterministic wheel speeds (rad/s) after dt under command `cmd` (clip, lag, accel).

    dt may be an array broadcasting against `wheels` (one duration per element)."""
    m = params.max_wheel_speed
    target = np.minimum(np.maximum(np.where(cmd == cmd, cmd, 0.0), -m), m)  # NaN -> 0
    if params.motor_tau > 0.0:
        step = (target - wheels) * (1.0 - np.exp(-np.asarray(dt) / params.motor_tau))
    else:
        step = target - wheels
    max_dw = (params.max_accel / params.wheel_radius) * np.asarray(dt)
    return wheels + np.minimum(np.maximum(step, -max_dw), max_dw)


def plant_step(
    state: PlantState,
    wheel_cmd: ArrayLike,
    dt: float,
    params: RobotParams,
    rng: np.random.Generator,
) -> PlantState:
    """Advance every robot by dt seconds under wheel commands (N, 2) [left, right] rad/s."""
    cmd = np.asarray(wheel_cmd, dtype=float).reshape(state.wheels.shape)
    new_wheels = wheel_response(state.wheels, cmd, dt, params)
    ground = 0.5 * (state.wheels + new_wheels)
    if params.slip > 0.0:
        std = params.slip * np.sqrt(SLIP_REF_DT_S / dt)
        ground = ground * (1.0 + std * rng.standard_normal(ground.shape))
    v, omega = wheels_to_body(ground[:, 0], ground[:, 1], params.wheel_radius, params.wheel_base)
    return PlantState(pose=unicycle_step(state.pose, v, omega, dt), wheels=new_wheels)


def body_velocity(
    state: PlantState, params: RobotParams
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(v m/s, omega rad/s) of the actual wheel speeds (without slip)."""
    return wheels_to_body(
        state.wheels[:, 0], state.wheels[:, 1], params.wheel_radius, params.wheel_base
    )
