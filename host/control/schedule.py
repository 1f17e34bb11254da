"""Drift-free tick schedule and camera-phase alignment (pure: times are passed in).

`Schedule` gives tick k at ``origin + k * period`` (monotonic seconds); an overrun
never accumulates drift: a tick that is late by more than one period is skipped
(counted), the next one is again on the grid.

`PhaseAligner` (optional, on by default in the service) moves the grid's origin so
that ticks fall just after the poses of a camera frame arrive: per tick it is told
how long the freshest pose waited before the tick (the *wait*); every `window` ticks
it shifts the origin by a low quantile of ``wait - margin`` (wrapped into one period,
bounded by `max_step_s`). The period itself never changes, so the command rate stays
exactly 1/period; only the phase follows the camera. Without alignment a pose waits
on average half a period (8 ms at 60 Hz) for the next tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Schedule:
    origin: float
    """Monotonic time of tick 0, s."""
    period: float
    k: int = 0
    skipped: int = 0

    def __post_init__(self) -> None:
        if not self.period > 0:
            raise ValueError(f"period must be > 0, got {self.period}")

    @property
    def next_time(self) -> float:
        return self.origin + self.k * self.period

    def advance(self, now: float) -> float:
        """Move to the next tick after the current one; skip ticks already missed.

        Returns the new next tick time. A tick counts as missed when `now` is already
        past it by more than one period.
        """
        self.k += 1
        late = now - self.next_time
        if late > self.period:
            missed = int(math.floor(late / self.period))
            self.k += missed
            self.skipped += missed
        return self.next_time

    def shift(self, delta_s: float) -> None:
        """Move the whole grid by `delta_s` (positive = later)."""
        self.origin += delta_s


@dataclass
class PhaseAligner:
    period: float
    margin_s: float = 0.0005
    """Target wait of the last pose of a frame before the tick, s."""
    window: int = 30
    quantile: float = 0.1
    max_step_s: float = 0.002
    deadband_s: float = 0.0001
    _waits: list[float] = field(default_factory=list)

    def observe(self, wait_s: float | None) -> float:
        """Record one tick's wait (None: no new pose this tick).

        Returns the shift to apply to the schedule now (s, positive = later; usually 0).
        """
        if wait_s is not None and math.isfinite(wait_s):
            self._waits.append(float(wait_s))
        if len(self._waits) < self.window:
            return 0.0
        T = self.period
        w = np.asarray(self._waits)
        self._waits.clear()
        # wrap (wait - margin) into [-T/2, T/2): a pose that just missed a tick shows up
        # with a wait of almost a period, i.e. "the tick was slightly too early"
        centred = np.mod(w - self.margin_s + T / 2, T) - T / 2
        early_by = float(np.quantile(centred, self.quantile))
        if abs(early_by) < self.deadband_s:
            return 0.0
        # ticks should come `early_by` sooner: shift the grid earlier (negative)
        return -max(-self.max_step_s, min(self.max_step_s, early_by))
