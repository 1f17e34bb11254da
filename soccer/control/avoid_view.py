"""What avoidance shows: the telemetry fields of a tick (pure; docs/topics.md).

`avoid_telemetry(loop, res)` gives, per robot of a `ControlLoop` tick, the avoidance state
(`off`, `free`, `avoiding`, `blocked`), the closest gap to another robot (m) and the path
ahead ([x, y] m), which the control service publishes in `Telemetry` and the dashboard draws.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from soccer.control.loop import ControlLoop, TickResult
from soccer.kernel.convert import finite_paths

FloatArray = NDArray[np.float64]
AvoidView = tuple[list[str], list[float | None], list[list[list[float]] | None]]
"""Per robot: avoidance state, closest gap (m), path ahead (`avoid_telemetry`)."""


def path_ahead(
    loop: ControlLoop, res: TickResult, points: int = 12, step_s: float = 0.15
) -> FloatArray:
    """(N, P, 2) the reference each robot follows next (m): the reference of this tick,
    while avoiding the carrot's chosen velocity for 0.3 s, then the nominal
    reference every `step_s` (NaN rows: no reference). For telemetry and the
    dashboard."""
    t = res.t + loop.params.period_s
    cols = [res.reference[:, :2]]
    av = res.avoid
    if av is not None:
        for k in (1, 2, 3):
            ahead = res.reference[:, :2] + av.v_cmd * (0.1 * k)
            cols.append(np.where(av.active[:, None], ahead, np.nan))
    for k in range(1, points + 1):
        cols.append(loop.refs.sample(t + k * step_s)[0][:, :2])
    return np.stack(cols, axis=1)

def avoid_telemetry(loop: ControlLoop, res: TickResult) -> AvoidView:
    """Per robot: avoidance state, closest gap (m), the path ahead (telemetry fields)."""
    n = loop.n
    av = res.avoid
    if av is None:
        return ["off"] * n, [None] * n, [None] * n
    state = np.where(av.blocked, "blocked", np.where(av.active, "avoiding", "free")).tolist()
    gaps = [(g if math.isfinite(g) else None) for g in np.round(av.min_gap_m, 4).tolist()]
    return state, gaps, finite_paths(np.round(path_ahead(loop, res), 4))
