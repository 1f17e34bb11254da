"""What arrives at the control service: its bus callbacks (the bus's threads).

`Intake` decodes each sample with the codecs derived from the schema module
(soccer/kernel/fastcodec.py), drops what does not decode (counted, logged, never raised
into the bus's thread) and stores the rest into the pure inboxes
(soccer/control/inbox.py): poses and detection frames into the `PoseBoard`, goals into
the `GoalInbox`, the e-stop into the `EstopFlag`, other robots, intents and unidentified
robots into the avoidance inboxes. A pose or frame that completes a frame calls
`on_complete` (the service's frame-triggered tick). The service (soccer/control/service.py)
subscribes these methods; docs/topics.md, "The hot path", has the topics.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from soccer.control.inbox import EstopFlag, GoalInbox, OthersInbox, PeersInbox, PoseBoard
from soccer.control.peers import INTENT
from soccer.fabric.bus import keys
from soccer.fabric.port import Sample
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import (
    DetectionFrame,
    Estop,
    Goal,
    MessageError,
    Pose,
    UnidentifiedRobots,
    decode,
)

log = logging.getLogger(__name__)

FRAME, POSE, ESTOP = codec(DetectionFrame), codec(Pose), codec(Estop)
UNIDENTIFIED = codec(UnidentifiedRobots)


def _decoded(sample: Sample, fast: Any, what: str) -> Any:
    """The decoded struct of a put sample; None for a delete or (logged) a bad payload."""
    if sample.kind != "put":
        return None
    try:
        return fast.decode(sample.payload)
    except MessageError as exc:
        log.warning("dropped %s %s: %s", what, sample.key, exc)
        return None


class Intake:
    """The service's bus callbacks over its inboxes. avoid: other robots, intents and
    unidentified robots are kept for avoidance (else dropped); on_complete: called in the
    receiving thread when a pose or frame completes a frame."""

    def __init__(
        self, board: PoseBoard, goals: GoalInbox, estop: EstopFlag, others: OthersInbox,
        peers: PeersInbox, *, avoid: bool, on_complete: Callable[[], None],
    ) -> None:
        self.board, self.goals, self.estop = board, goals, estop
        self.others, self.peers = others, peers
        self.avoid, self.on_complete = avoid, on_complete

    def on_detections(self, sample: Sample) -> None:
        self._take(sample, FRAME, self._on_frame)

    def _on_frame(self, frame: Any, now: float) -> bool:
        """A detection frame: ours to the board, every other robot to avoidance."""
        complete, foreign = self.board.store_frame(frame, now)
        if self.avoid and foreign:
            for r in frame.robots:
                if r.robot_id not in self.board.slot:
                    self.others.add(r.robot_id, r.x, r.y, frame.t_capture)
        return complete

    def on_any_pose(self, sample: Sample) -> None:
        """A per-robot pose (one subscription for all, not vision's derived copies): ours
        go to the board as `on_pose` takes them, the others' to avoidance."""
        if sample.kind != "put" or sample.attachment == keys.DERIVED:
            return
        try:
            rid = int(sample.key.split("/")[2])
        except (IndexError, ValueError):
            return
        if rid in self.board.slot:
            self._take(sample, POSE, functools.partial(self.board.on_pose, rid))
            return
        try:
            msg = POSE.decode(sample.payload)
        except MessageError:
            return  # a bad pose of another robot: that robot is just not seen
        if msg.robot_id == rid:
            self.others.add(msg.robot_id, msg.x, msg.y, msg.t_capture)

    def on_intent(self, sample: Sample) -> None:
        """Another control instance's `Intent` (its robots' carrots) for avoidance."""
        msg = _decoded(sample, INTENT, "intent")
        if msg is not None:
            self.peers.add(msg.instance, msg.t, msg.robots)

    def on_unidentified(self, sample: Sample) -> None:
        """Robots vision saw without an id: obstacles for avoidance (tracked, extrapolated)."""
        msg = _decoded(sample, UNIDENTIFIED, "unidentified robots")
        if msg is None:
            return
        xy = np.array([(r.x, r.y) for r in msg.robots], dtype=float).reshape(-1, 2)
        self.others.add_unidentified(msg.t_capture, xy)

    def on_pose(self, robot_id: int, sample: Sample) -> None:
        if sample.attachment == keys.DERIVED:
            return  # vision's own per-robot poses: its detection frame already came
        self._take(sample, POSE, functools.partial(self.board.on_pose, robot_id))

    def _take(self, sample: Sample, fast: Any, store: Any) -> None:
        """Decode a pose-carrying sample, store it; tick at once if it completes a frame."""
        if sample.kind != "put":
            return
        now = time.monotonic()
        try:
            msg = fast.decode(sample.payload)
        except MessageError as exc:
            self.board.reject(f"{sample.key}: {exc}")
            return
        if store(msg, now):
            self.on_complete()

    def on_goal(self, robot_id: int, sample: Sample) -> None:
        if sample.kind == "delete":
            self.goals.on_goal(robot_id, None)
            return
        try:
            self.goals.on_goal(robot_id, decode(Goal, sample.payload))
        except MessageError as exc:
            self.goals.reject(f"{sample.key}: {exc}")

    def on_estop(self, sample: Sample) -> None:
        msg = _decoded(sample, ESTOP, "estop")
        if msg is not None:
            self.estop.on_estop(msg)
