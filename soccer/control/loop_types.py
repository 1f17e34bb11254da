"""The data of one control tick (`soccer.control.loop.ControlLoop.tick`): what it returns
(`TickResult`) and what an avoidance stage sees (`ShapeInput`, `ReferenceShaper`); see the
module doc of soccer/control/loop.py for the seam. Rows are robot slots."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid import AvoidResult
from soccer.control.supervisor import Decision

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class TickResult:
    """Everything one tick decided, row per robot slot."""

    t: float
    decision: Decision
    controller: list[str]
    """Controller name per slot (shared between ticks until a goal changes it: read only)."""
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


@dataclass(frozen=True)
class ShapeInput:
    """What an avoidance stage sees each tick (row per slot; see the module doc)."""

    t: float
    """Tick time, s; the reference is for t + period."""
    period_s: float
    robot_ids: list[int]
    world: IntArray
    """(N,) field of each slot; only slots of the same world interact."""
    state: NDArray[np.int8]
    """(N,) supervisor states (soccer.control.supervisor)."""
    run: NDArray[np.bool_]
    """(N,) slots whose controller runs this tick."""
    measured: FloatArray
    """(N,3) latest (delayed) measured pose, NaN: none."""
    t_capture: FloatArray
    """(N,) its capture time, s."""
    estimate: FloatArray
    """(N,3) this tick's Y_c(k+1), the predicted pose at t + period (NaN: not run)."""
    ref_next: FloatArray
    """(N,3) planned Y_r(k+1) (NaN: no reference)."""
    ref_vel: FloatArray
    """(N,2) its (v m/s, omega rad/s)."""
    goal: FloatArray
    """(N,3) goal poses (NaN: none)."""


class ReferenceShaper(Protocol):
    def __call__(self, inp: ShapeInput) -> tuple[FloatArray, FloatArray]:
        """The reference (N,3) and (v, omega) (N,2) to track instead of inp.ref_next /
        inp.ref_vel (return them unchanged to leave a slot alone)."""
        ...
