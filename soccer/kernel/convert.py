"""Wire <-> domain: the one place messages become arrays and arrays messages.

Inside, a pose is a row `(x, y, theta)` (m, m, rad; theta wrapped by
`soccer.kernel.kinematics.wrap_angle`) and a set of robots is an `(N, 3)` float array with
a parallel `(N,)` array of robot ids; "no pose" is a row of NaN. On the wire a pose is
`Pose2D` (or the `x, y, theta` of `Pose`, `Goal`, `TruthRobot`), "no pose" is `None`
(docs/architecture.md §2-§3). Pure: numpy and the message models only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.kernel.messages import Cmd, Pose, Pose2D, Truth, TruthBall, TruthRobot

FloatArray = NDArray[np.float64]
NAN_ROW: tuple[float, float, float] = (math.nan, math.nan, math.nan)


class HasPose(Protocol):
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def theta(self) -> float: ...


def pose_row(p: HasPose | None) -> tuple[float, float, float]:
    """A message's pose (`Pose2D`, `Pose`, `Goal`, `TruthRobot`) as a row; NaN for None."""
    return NAN_ROW if p is None else (p.x, p.y, p.theta)


def pose_list(p: HasPose | None) -> list[float] | None:
    """A message's pose as a JSON list `[x, y, theta]`, or None."""
    return None if p is None else [p.x, p.y, p.theta]


def pose2d(row: Sequence[float] | FloatArray) -> Pose2D | None:
    """A row `(x, y, theta)` as `Pose2D`; None when any value is not finite."""
    x, y, th = (float(v) for v in row)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        return None
    return Pose2D(x=x, y=y, theta=th)


def finite_paths(pts: ArrayLike) -> list[list[list[float]] | None]:
    """(N, P, 2) points, m -> per row its finite points as [x, y] lists, in order (None:
    not one finite point): a path on the wire (`Telemetry.path`, `IntentRobot.path`)."""
    pts = np.asarray(pts, dtype=float)
    good: NDArray[np.bool_] = np.isfinite(pts).all(axis=2)
    every: list[bool] = np.all(good, axis=1).tolist()
    some: list[bool] = np.any(good, axis=1).tolist()
    out: list[list[list[float]] | None] = []
    for row, g, all_ok, any_ok in zip(pts.tolist(), good.tolist(), every, some, strict=True):
        out.append(None if not any_ok else row if all_ok
                   else [p for p, k in zip(row, g, strict=True) if k])
    return out


def finite_or_none(x: float) -> float | None:
    """A number for an optional message field: NaN/inf (no value) become None."""
    return x if math.isfinite(x) else None


def none_as_nan(x: float | None) -> float:
    """The inverse of `finite_or_none`."""
    return math.nan if x is None else float(x)


def pose_messages(
    ids: ArrayLike, poses: ArrayLike, confidence: ArrayLike, *, t_capture: float,
    t_sent: float, camera: int, frame: int, min_confidence: float = 0.0,
) -> list[Pose]:
    """One camera frame's detections, `(N,)` ids, `(N, 3)` poses and `(N,)` confidences,
    as `Pose` messages; weaker than `min_confidence` dropped, confidence clipped to 0..1."""
    rows = np.asarray(poses, float).reshape(-1, 3).tolist()
    conf = np.asarray(confidence, float).reshape(-1).tolist()
    return [
        Pose(robot_id=int(rid), x=x, y=y, theta=th, t_capture=t_capture, t_sent=t_sent,
             camera=camera, frame=frame, confidence=min(1.0, max(0.0, c)))
        for rid, (x, y, th), c in zip(np.asarray(ids).reshape(-1).tolist(), rows, conf,
                                      strict=True)
        if c >= min_confidence
    ]


def pose_arrays(msgs: Sequence[Pose]) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
    """`Pose` messages as `(N,)` ids, `(N, 3)` poses and `(N,)` confidences."""
    ids = np.array([m.robot_id for m in msgs], dtype=np.int64)
    poses = np.array([pose_row(m) for m in msgs], dtype=float).reshape(-1, 3)
    return ids, poses, np.array([m.confidence for m in msgs], dtype=float)


def truth_message(
    t: float, ids: ArrayLike, poses: ArrayLike, v: ArrayLike, omega: ArrayLike,
    ball: ArrayLike | None = None, contacts: ArrayLike | None = None,
) -> Truth:
    """The simulated world at wall time `t`: `(N,)` ids, `(N, 3)` poses, `(N,)` body speeds
    (m/s, rad/s), the ball `(x, y)` or None, and `(N,)` robot-robot contacts (default 0)."""
    rows = np.asarray(poses, float).reshape(-1, 3).tolist()
    vs = np.asarray(v, float).reshape(-1).tolist()
    ws = np.asarray(omega, float).reshape(-1).tolist()
    cs = (np.zeros(len(vs), dtype=np.int64) if contacts is None
          else np.asarray(contacts, dtype=np.int64).reshape(-1)).tolist()
    robots = [
        TruthRobot(robot_id=int(i), x=x, y=y, theta=th, v=vk, omega=wk, contacts=ck)
        for i, (x, y, th), vk, wk, ck in zip(np.asarray(ids).reshape(-1).tolist(), rows, vs,
                                             ws, cs, strict=True)
    ]
    b = None
    if ball is not None:
        bx, by = (float(c) for c in np.asarray(ball, float).reshape(2))
        b = TruthBall(x=bx, y=by)
    return Truth(t=t, robots=robots, ball=b)


def truth_arrays(
    msg: Truth,
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """The inverse of `truth_message`: ids, poses `(N, 3)`, v, omega, ball `(2,)` or None."""
    r = msg.robots
    return (
        np.array([k.robot_id for k in r], dtype=np.int64),
        np.array([pose_row(k) for k in r], dtype=float).reshape(-1, 3),
        np.array([k.v for k in r], dtype=float),
        np.array([k.omega for k in r], dtype=float),
        None if msg.ball is None else np.array([msg.ball.x, msg.ball.y], dtype=float),
    )


def truth_poses(msg: Truth) -> dict[int, tuple[float, float, float]]:
    """Truth as robot id -> pose row."""
    return {k.robot_id: pose_row(k) for k in msg.robots}


def cmd_wheels(cmds: Sequence[Cmd]) -> tuple[NDArray[np.int64], FloatArray]:
    """Commands as `(N,)` robot ids and `(N, 2)` wheel speeds (left, right), rad/s."""
    ids = np.array([c.robot_id for c in cmds], dtype=np.int64)
    wheels = np.array([(c.omega_left, c.omega_right) for c in cmds], dtype=float)
    return ids, wheels.reshape(-1, 2)
