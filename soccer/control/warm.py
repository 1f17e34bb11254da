"""Compile (or load from the disk cache) every kernel of the loop step before it is needed.

The kernels (soccer/control/kernels.py) are compiled on their first call for the argument
types of that call. `warm_kernels` makes those first calls the way the loop makes them: a
throw-away one-robot `ControlLoop` with the caller's parameters drives to a goal with
every controller, through a stale camera and an e-stop, so that no real tick pays for a
compilation. With the cache (`cache=True`, NUMBA_CACHE_DIR in the container) this loads
the compiled code; the first start on a machine compiles it (docs/control.md, "Speed of
the loop step", has both times). Pure: time is passed in (s).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from soccer.control.controllers import CONTROLLER_NAMES
from soccer.control.fuzzy import METHODS, paper_fuzzy
from soccer.control.inbox import PoseBoard
from soccer.control.orca import orca_lines, solve_lines


def warm_kernels(params: object | None = None, t0: float = 0.0) -> int:
    """Run the loop step through every path once; returns the ticks run. params: the
    caller's `LoopParams` (None: the defaults)."""
    from soccer.control.avoid import AvoidParams
    from soccer.control.loop import ControlLoop, LoopParams

    lp = params if isinstance(params, LoopParams) else LoopParams()
    T = lp.period_s
    ticks = 0
    t = t0
    # the caller's loop, and one with avoidance (its kernels too, whatever the caller runs:
    # `python -m soccer.control.warm` fills the cache for every configuration)
    for p in (lp, replace(lp, avoid=lp.avoid or AvoidParams())):
        loop = ControlLoop([0, 1], p)
        pose = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]])
        for name in (lp.default_controller, *CONTROLLER_NAMES):
            loop.set_goal(0, (0.3, 0.1, 0.5), controller=name)
            loop.set_goal(1, (0.0, 0.1, 0.5), controller=name)
            for k in range(12):
                t += T
                stale = k == 6  # no pose: the supervisor's stale branch, then a replan
                tc = np.full(2, np.nan if stale else t - 0.05)
                loop.tick(t, pose, tc, estop=k == 9, others_xy=np.array([[0.2, 0.2]]),
                          others_vel=np.zeros((1, 2)), others_span=np.zeros(1))
                ticks += 1
    for m in METHODS:
        paper_fuzzy(m).infer(np.zeros(1), np.zeros(1))
    point, nrm = orca_lines(np.ones((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)),
                            np.full((1, 1), 0.2), np.full((1, 1), 0.5), 1.0, T)
    solve_lines(np.zeros((1, 2)), point, nrm, np.ones((1, 1), dtype=bool), 1.0)
    loop._sent.odometry_at(np.array([t0]))
    PoseBoard([0]).warm_up()
    return ticks


if __name__ == "__main__":  # `python -m soccer.control.warm`: fill the cache (make, Docker)
    import time

    t = time.perf_counter()
    n = warm_kernels()
    print(f"control kernels ready ({n} warm-up ticks, {time.perf_counter() - t:.1f} s)")
