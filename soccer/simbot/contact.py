"""Robot-robot contact: robots are rigid disks of radius ROBOT_RADIUS_M that never pass
through each other (pure, vectorised over robots; no clocks, no I/O).

Model (docs/simbot.md, "Contact"): after each plant step every pair of robots whose disks
overlap is separated along the line of centres, each robot taking half of the overlap
(equal masses). The overlap of a step is the relative motion of that step along the normal
(the pair did not overlap before it), so this is a perfectly inelastic impact on the
step's displacements: a robot driving into a resting one pushes it at half speed, two
robots driving head-on stop, a robot sliding past another is deflected along the tangent.
Nothing jumps further than its own step's motion (no teleporting). Several Jacobi passes
with the walls' clamp between them resolve clusters and robots pinned against a wall;
the remaining overlap is below `tolerance_m` (default 0.1 mm, the contract is 1 mm).

`ContactState.contacts` counts, per robot, the contacts begun: a pair enters contact when
its disks overlap before resolution and leaves it when the centres are more than
`release_m` beyond touching again (hysteresis, so resting contact is counted once).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from soccer.kernel.field import ROBOT_RADIUS_M

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ContactParams:
    radius_m: float = ROBOT_RADIUS_M
    tolerance_m: float = 1e-4
    """Stop iterating once every overlap is below this, m."""
    release_m: float = 1e-3
    """A pair leaves contact when its centres are this far beyond 2 radius_m, m."""
    max_iter: int = 30


class ContactState:
    """Which pairs touch, and how many contacts each robot has begun."""

    def __init__(self, n: int) -> None:
        self.touching = np.zeros((n, n), dtype=bool)
        self.contacts = np.zeros(n, dtype=np.int64)

    @property
    def n(self) -> int:
        return int(self.contacts.shape[0])


def pair_distances(xy: FloatArray) -> FloatArray:
    """(N, N) centre distances, m; the diagonal is +inf."""
    d = xy[:, None, :] - xy[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(dist, np.inf)
    return dist


def resolve(
    xy: FloatArray,
    prev_xy: FloatArray,
    state: ContactState,
    params: ContactParams | None = None,
    clamp: Callable[[FloatArray], FloatArray] | None = None,
) -> FloatArray:
    """Positions (N, 2) after this step's motion `prev_xy` -> `xy` with overlaps removed.

    `clamp` keeps positions inside the walls (applied between passes). Updates `state`
    (contact begins/ends, counts). `prev_xy` gives the normal of a pair whose centres
    coincide after the step (then the pair is separated along its previous offset)."""
    p = params or ContactParams()
    out = np.array(xy, dtype=float, copy=True)
    n = out.shape[0]
    if n < 2:
        return clamp(out) if clamp is not None else out
    two_r = 2.0 * p.radius_m
    began = pair_distances(out) < two_r
    for _ in range(p.max_iter):
        d = out[:, None, :] - out[None, :, :]
        dist = np.hypot(d[..., 0], d[..., 1])
        np.fill_diagonal(dist, np.inf)
        pen = two_r - dist
        hit = pen > p.tolerance_m
        if not hit.any():
            break
        degenerate = hit & (dist < 1e-12)
        if degenerate.any():  # coincident centres: separate along where they came from
            dp = prev_xy[:, None, :] - prev_xy[None, :, :]
            d = np.where(degenerate[..., None], dp, d)
            dist = np.where(degenerate, np.hypot(d[..., 0], d[..., 1]), dist)
            still = degenerate & (dist < 1e-12)
            ii, jj = np.nonzero(still)
            d[ii, jj] = np.where((ii < jj)[:, None], [1.0, 0.0], [-1.0, 0.0])
            dist = np.where(still, 1.0, dist)
        normal = d / np.where(dist > 0, dist, 1.0)[..., None]
        push = np.where(hit, 0.5 * pen, 0.0)
        out = out + (push[..., None] * normal).sum(axis=1)
        if clamp is not None:
            out = clamp(out)
    dist = pair_distances(out)
    new = began & ~state.touching
    state.contacts += new.sum(axis=1)
    state.touching = (state.touching | began) & (dist <= two_r + p.release_m)
    return out
