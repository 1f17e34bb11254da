"""Guards that keep the margins between carrots margins between robots (pure; m, s).

Avoidance (soccer/control/avoid.py) keeps carrots apart; a robot that does not follow its
carrot (live on a loaded machine: simbot, radio or control descheduled) would not be. Two
guards, both from what is measured (docs/control.md, "Avoidance"):

- `leash`: a carrot that would move on while more than `leash_m` ahead of its robot slows, and
  stands at twice it;
- `error_peak`: each robot's measured tracking error, kept as a decaying peak; the part over
  half the margin enlarges its disk (ORCA-DD's enlargement by the tracking error, Snape et al.
  2010, here measured instead of bounded a priori).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def leash(
    xy_now: FloatArray, xy_next: FloatArray, run: BoolArray, estimate: FloatArray | None,
    behind: FloatArray | None, leash_m: float,
) -> tuple[BoolArray, FloatArray]:
    """(wait (N,), speed factor (N,)) for carrots at xy_now going to xy_next (N, 2).

    A row waits when its carrot would move on while more than `leash_m` ahead of its robot:
    of its predicted position `estimate` (N, 2+), or as far as its last measured pose was
    behind it (`behind` (N,), the tracking error at that capture time: what the predictor
    cannot see when the robot did not drive as commanded). The factor is 1 at the leash and 0
    at twice it. NaN estimates/errors count as on the carrot."""
    n = xy_now.shape[0]
    factor = np.ones(n)
    if estimate is None or leash_m <= 0:
        return np.zeros(n, dtype=bool), factor
    est = np.asarray(estimate, dtype=float)[:, :2]
    lag = np.hypot(*(xy_next - est).T)
    now = np.hypot(*(xy_now - est).T)
    ok = np.isfinite(lag) & np.isfinite(now)
    lag, now = np.where(ok, lag, 0.0), np.where(ok, now, 0.0)
    away = lag > now
    if behind is not None:
        b = np.asarray(behind, dtype=float).reshape(n)
        b = np.where(np.isfinite(b), b, 0.0)
        moving = np.hypot(*(xy_next - xy_now).T) > 1e-9
        away = away | ((b > lag) & moving)
        lag = np.maximum(lag, b)
    factor = np.clip(2.0 - lag / leash_m, 0.0, 1.0)
    return run & (lag > leash_m) & away, factor


def error_peak(
    peak: FloatArray, behind: FloatArray | None, run: BoolArray, decay_m: float, free_m: float,
) -> tuple[FloatArray, FloatArray]:
    """(new peak (N,), disk enlargement (N,)): the peak of the measured tracking error
    `behind` (N,) of the running rows, decayed by `decay_m` per call; the enlargement is the
    peak beyond `free_m` (what the margin already covers)."""
    if behind is not None:
        b = np.nan_to_num(np.asarray(behind, dtype=float).reshape(peak.shape))
        peak = np.maximum(np.where(run, b, 0.0), peak - decay_m)
    return peak, np.maximum(0.0, peak - free_m)
