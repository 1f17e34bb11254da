"""Drift-free tick schedule and camera-phase alignment (pure: times are passed in).

`Schedule` gives tick k at ``origin + k * period`` (monotonic seconds); an overrun
never accumulates drift: a tick that is late by more than one period is skipped
(counted), the next one is again on the grid.

`PhaseAligner` (optional, on by default in the service) moves the grid's origin so
that ticks fall just after the poses of a camera frame arrive: per tick it is told
how long the freshest pose waited before the tick (the *wait*); every `window` ticks
it looks at the smallest ``wait - margin`` (wrapped into one period): negative (a pose
came too close to or after its tick) -> the grid moves later by that much at once;
positive -> it creeps earlier by `gain` x that slack. Steps are bounded by `max_step_s`.
A pose that clearly missed its tick (waited more than half a period) moves the grid
later at once. Missing a tick costs that pose a whole period, hence the asymmetry.
The period never changes, so the command rate stays exactly 1/period; only the
phase follows the camera. Without alignment a pose waits anywhere between 0 and one
period (fixed by the arbitrary phase between camera and control clocks).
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
    window: int = 15
    gain: float = 0.5
    max_step_s: float = 0.003
    deadband_s: float = 0.0001
    _waits: list[float] = field(default_factory=list)

    def observe(self, wait_s: float | None) -> float:
        """Record one tick's wait (None: no new pose this tick).

        Returns the shift to apply to the schedule now (s, positive = later; usually 0).
        """
        T = self.period
        if wait_s is not None and math.isfinite(wait_s):
            self._waits.append(float(wait_s))
            if wait_s > T / 2 + self.margin_s:  # a pose missed its tick: react now
                self._waits.clear()
                return min(self.max_step_s, T - wait_s + self.margin_s)
        if len(self._waits) < self.window:
            return 0.0
        w = np.asarray(self._waits)
        self._waits.clear()
        # wrap (wait - margin) into [-T/2, T/2): a pose that just missed a tick shows up
        # with a wait of almost a period, i.e. "the tick was slightly too early"
        centred = np.mod(w - self.margin_s + T / 2, T) - T / 2
        slack = float(np.min(centred))
        if slack < 0.0:
            # some poses came too close to (or after) their tick: move later at once
            return min(self.max_step_s, -slack)
        early_by = self.gain * slack  # all poses had slack: creep earlier, damped
        if early_by < self.deadband_s:
            return 0.0
        return -min(self.max_step_s, early_by)
