"""What a tick sends: the command batch now, everything else after it, off the hot path.

`cmd_batch` builds the tick's `CmdBatch` (the one message the radio waits for);
`telemetry` builds each robot's `Telemetry`; both are pure functions of a
`TickResult`, returning the generated structs of `soccer.kernel.fastcodec.codec`.
`Outbox` is a worker thread that, after the batch is out, encodes and publishes the
per-robot `cmd` (for tools; marked `keys.DERIVED`) and `telemetry`, so none of that
runs before the last command has left (docs/topics.md, "The hot path").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from soccer.control.avoid_view import AvoidView
from soccer.control.loop import TickResult
from soccer.control.supervisor import STATE_NAMES
from soccer.fabric.worker import BoundedWorker
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import Cmd, CmdBatch, Command, Pose2D, PoseError, Telemetry

CMD, BATCH, TEL = codec(Cmd), codec(CmdBatch), codec(Telemetry)
_Cmd, _Batch, _Tel = CMD.struct, BATCH.struct, TEL.struct
_P2, _PE, _Cm = codec(Pose2D).struct, codec(PoseError).struct, codec(Command).struct


def cmd_batch(
    instance: str, t: float, robot_ids: list[int], seq: list[int], res: TickResult,
    t_capture: np.ndarray,
) -> Any:
    """The tick's `CmdBatch` struct: one `Cmd` per robot, all with `t_issue = t`; a
    non-finite `t_capture` (no pose) becomes null; `stop` marks a deliberate zero."""
    zero = res.decision.zero.tolist()
    wl, wr = res.omega_left.tolist(), res.omega_right.tolist()
    v, w, tcs = res.v.tolist(), res.omega.tolist(), t_capture.tolist()
    cmds = [
        _Cmd(robot_id=rid, seq=seq[i], omega_left=wl[i], omega_right=wr[i], v=v[i],
             omega=w[i], t_issue=t, t_capture=tcs[i] if math.isfinite(tcs[i]) else None,
             stop=zero[i])
        for i, rid in enumerate(robot_ids)
    ]
    return _Batch(instance=instance, t_issue=t, cmds=cmds)


def _p2(row: list[float]) -> Any:
    x, y, th = row
    return _P2(x=x, y=y, theta=th) if math.isfinite(x + y + th) else None


def _f(x: float) -> float | None:
    return x if math.isfinite(x) else None


def telemetry(res: TickResult, robot_ids: list[int], instance: str,
              avoid: AvoidView | None = None) -> list[Any]:
    """Each robot's `Telemetry` struct for this tick (NaN parts become null); `avoid`:
    the avoidance fields (`soccer.control.avoid_view.avoid_telemetry`), None: absent."""
    states = res.decision.state.tolist()
    meas, pred, comp = res.measured.tolist(), res.predicted.tolist(), res.compensated.tolist()
    ref, goal, err = res.reference.tolist(), res.goal.tolist(), res.error.tolist()
    delay, terr = res.delay.tolist(), res.tracking_error.tolist()
    v, w = res.v.tolist(), res.omega.tolist()
    wl, wr = res.omega_left.tolist(), res.omega_right.tolist()
    out = []
    for i, rid in enumerate(robot_ids):
        e = err[i]
        out.append(_Tel(
            robot_id=rid, t=res.t, state=STATE_NAMES[states[i]], controller=res.controller[i],
            measured=_p2(meas[i]), predicted=_p2(pred[i]), compensated=_p2(comp[i]),
            reference=_p2(ref[i]), goal=_p2(goal[i]),
            error=_PE(x=e[0], y=e[1], theta=e[2], d=e[3]) if math.isfinite(sum(e)) else None,
            delay=_f(delay[i]), tracking_error=_f(terr[i]),
            command=_Cm(v=v[i], omega=w[i], omega_left=wl[i], omega_right=wr[i]),
            instance=instance,
            **({} if avoid is None else {"avoidance": avoid[0][i], "min_gap": avoid[1][i],
                                         "path": avoid[2][i]}),
        ))
    return out


@dataclass
class Sent:
    """One tick's output handed to the worker: the batch (already out) and the result."""

    batch: Any
    res: TickResult | None
    derive: Callable[[], AvoidView | None] | None = None
    """Called on the worker's thread before the tick's messages: the service's work that
    can wait for the batch (soccer/control/service.py `_after_batch`); it returns the
    avoidance telemetry fields of the tick (None: absent)."""


class Outbox:
    """Worker thread: per-robot `cmd` and `telemetry` of each tick, after its batch.

    `publish(slot, kind, payload)` is the service's put (kind "cmd" or "telemetry").
    At most `depth` ticks wait (`soccer.fabric.worker.BoundedWorker`: the oldest is
    dropped and counted, the hot path never waits). The `TickResult` arrays must be the
    tick's own (`ControlLoop.tick` returns fresh arrays each tick)."""

    def __init__(
        self, robot_ids: list[int], instance: str,
        publish: Callable[[int, str, bytes], None], depth: int = 4, delay_s: float = 0.0,
    ) -> None:
        """delay_s: each tick's messages go out no earlier than this after its submit."""
        self.robot_ids, self.instance, self._publish = robot_ids, instance, publish
        self._worker: BoundedWorker[Sent] = BoundedWorker(
            self.send, name="control-outbox", depth=depth, delay_s=delay_s
        )

    @property
    def dropped(self) -> int:
        return self._worker.dropped

    def submit(self, item: Sent) -> None:
        self._worker.submit(item)

    def send(self, item: Sent) -> None:
        avoid = None if item.derive is None else item.derive()
        for i, c in enumerate(item.batch.cmds):
            self._publish(i, "cmd", CMD.encode(c))
        if item.res is not None:
            for i, tel in enumerate(telemetry(item.res, self.robot_ids, self.instance, avoid)):
                self._publish(i, "telemetry", TEL.encode(tel))

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait (bounded) until every submitted tick is published."""
        return self._worker.flush(timeout_s)

    def close(self, timeout_s: float = 2.0) -> None:
        self._worker.close(timeout_s)
