"""The loop's step for mixed controllers and avoidance (`ControlLoop._step`, loop.py).

`prepare_groups` / `command_groups`: one vectorised `prepare` / `command` per controller
in use, on its rows (rows of other controllers and rows not run NaN / zero);
`avoid_step`: `Avoider.step` with the others merged with the other instances' intents
(soccer/control/peers.py). The compiled common tick (soccer/control/fast_tick.py) does
the same for one controller.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid import AvoidResult
from soccer.control.controllers import CONTROLLER_NAMES
from soccer.control.kernels import zero_nonfinite
from soccer.control.peers import PeerView, merge
from soccer.control.step import Controller, Prepared

if TYPE_CHECKING:
    from soccer.control.loop import ControlLoop

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def avoid_step(
    loop: ControlLoop, t: float, run: NDArray[np.bool_], now: FloatArray, ref_next: FloatArray,
    ref_vel: FloatArray, est: FloatArray, nom_now: FloatArray,
    nom_done: NDArray[np.bool_], behind: FloatArray, others_xy: FloatArray | None,
    others_vel: FloatArray | None, others_span: FloatArray | None,
    others_ids: IntArray | None, peers: PeerView | None,
) -> AvoidResult:
    """`Avoider.step` on the nominal reference at t (nom_now) and t + T, with the
    others merged with the peers (see `tick`)."""
    assert loop.avoider is not None
    nb = None
    if peers is not None and others_xy is not None:
        m = np.asarray(others_xy).reshape(-1, 2).shape[0]
        nb = merge(others_ids, others_xy,
                   np.zeros((m, 2)) if others_vel is None else others_vel,
                   np.zeros(m) if others_span is None else others_span, peers)
    elif peers is not None:
        nb = merge(None, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), peers)
    av = loop.avoider.step(
        t, nom_now, ref_next, ref_vel, run, now, loop.goal, nom_done,
        others_xy if nb is None else nb.xy, others_vel if nb is None else nb.vel,
        world=loop.world, others_span=others_span if nb is None else nb.span,
        others_peer=None if nb is None else nb.peer,
        others_moving=None if nb is None else nb.moving, estimate=est,
        behind=behind, others_excess=None if nb is None else nb.excess,
    )
    return av


def prepare_groups(
    loop: ControlLoop, t: float, run: NDArray[np.bool_], pose: FloatArray, t_capture: FloatArray,
    ref_next: FloatArray, ref_vel: FloatArray,
) -> list[tuple[NDArray[np.bool_], Controller, Prepared]]:
    """`prepare` of every controller in use, on its rows (others NaN)."""
    groups = []
    ck = loop.controller_k
    uniform = bool((ck == ck[0]).all())  # (np.unique is slow for the common case)
    ks = ([int(ck[0])] if run.any() else []) if uniform else np.unique(ck[run]).tolist()
    for k in ks:
        rows = run if uniform else run & (ck == k)
        ctl = loop._controller(CONTROLLER_NAMES[k])
        if rows.all():
            p, rn, rv = pose, ref_next, ref_vel
        else:
            rc = rows[:, None]
            p = np.where(rc, pose, np.nan)
            rn, rv = np.where(rc, ref_next, np.nan), np.where(rc, ref_vel, 0.0)
        groups.append((rows, ctl, ctl.prepare(t, p, t_capture, rn, rv, loop.goal)))
    return groups


def command_groups(
    loop: ControlLoop, groups: list[tuple[NDArray[np.bool_], Controller, Prepared]],
    ref_next: FloatArray, ref_vel: FloatArray,
) -> tuple[FloatArray, ...]:
    """`command` of every prepared controller; (v, omega, left, right, predicted,
    compensated, error), zero / NaN on rows not run."""
    n = loop.n
    if len(groups) == 1 and bool(groups[0][0].all()):
        o = groups[0][1].command(groups[0][2], ref_next, ref_vel)
        zero_nonfinite(o.v, o.omega, o.omega_left, o.omega_right)  # never send NaN
        return o.v, o.omega, o.omega_left, o.omega_right, o.predicted, o.compensated, o.error
    v, w, wl, wr = (np.zeros(n) for _ in range(4))
    ym, yc = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    err = np.full((n, 4), np.nan)
    for rows, ctl, prep in groups:
        rc = rows[:, None]
        o = ctl.command(prep, np.where(rc, ref_next, np.nan), np.where(rc, ref_vel, 0.0))
        for dst, src in ((v, o.v), (w, o.omega), (wl, o.omega_left), (wr, o.omega_right),
                         (ym, o.predicted), (yc, o.compensated), (err, o.error)):
            dst[rows] = src[rows]
    zero_nonfinite(v, w, wl, wr)  # never send NaN to a robot
    return v, w, wl, wr, ym, yc, err
