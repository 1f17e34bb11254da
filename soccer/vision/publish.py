"""How vision publishes a frame's detections: one `DetectionFrame` now, the rest after.

`detection_frame` (pure) turns one frame's detections into the camera's `DetectionFrame`
struct (at most one entry per robot id: the most confident). `FramePublisher` puts it on
`soccer/vision/{camera}/detections` (what control's hot path reads) and hands the
per-robot `soccer/robot/{id}/pose` and the `soccer/ball` derived from it to a worker
thread, so users and tools (web, record, plain subscribers) keep their topics without
delaying the frame. Derived poses carry the `keys.DERIVED` attachment: control skips
them (it has the frame). The worker puts them `delay_s` (default 4 ms) after the frame:
a control process that receives them while it ticks on the frame pays for the callbacks
(about 0.4-0.7 ms of its tick -> batch on the 2-core VM), and 4 ms later its batch is out.
See docs/topics.md, "The hot path".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from soccer.fabric.bus import keys
from soccer.fabric.port import Bus, Publisher
from soccer.fabric.worker import BoundedWorker
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import Ball, DetectedBall, DetectedRobot, DetectionFrame, Pose
from soccer.vision.detect import Detections

FRAME, POSE, BALL = codec(DetectionFrame), codec(Pose), codec(Ball)
_Robot, _Ball = codec(DetectedRobot).struct, codec(DetectedBall).struct


_DETECTED: Any = object()


def detection_frame(
    det: Detections, t_capture: float, t_sent: float, camera: int, frame: int,
    min_confidence: float = 0.0, ball: Any = _DETECTED,
) -> Any:
    """The `DetectionFrame` struct of one frame's detections (pure). Detections below
    `min_confidence` are left out; of two with the same id the more confident stays.
    `ball`: the ball's field (x, y) to send (the service passes its tracked ball,
    soccer/vision/ball.py) or None; by default the detector's own `det.ball`."""
    best: dict[int, tuple[float, Any]] = {}
    for rid, (x, y, th), conf in zip(det.ids, det.poses, det.confidence, strict=True):
        c = float(np.clip(conf, 0.0, 1.0))
        if conf < min_confidence or (int(rid) in best and best[int(rid)][0] >= c):
            continue
        best[int(rid)] = (c, _Robot(robot_id=int(rid), x=float(x), y=float(y),
                                    theta=float(th), confidence=c))
    xy = det.ball if ball is _DETECTED else ball
    b = None if xy is None else _Ball(x=float(xy[0]), y=float(xy[1]))
    return FRAME.struct(camera=camera, frame=frame, t_capture=t_capture, t_sent=t_sent,
                        robots=[r for _, r in best.values()], ball=b)


def derived(frame: Any) -> tuple[list[Any], Any]:
    """The per-robot `Pose` structs and the `Ball` struct (or None) a frame stands for."""
    poses = [
        POSE.struct(robot_id=r.robot_id, x=r.x, y=r.y, theta=r.theta,
                    t_capture=frame.t_capture, t_sent=frame.t_sent, camera=frame.camera,
                    frame=frame.frame, confidence=r.confidence)
        for r in frame.robots
    ]
    b = frame.ball
    ball = None if b is None else BALL.struct(
        x=b.x, y=b.y, t_capture=frame.t_capture, t_sent=frame.t_sent, camera=frame.camera,
        frame=frame.frame,
    )
    return poses, ball


class FramePublisher:
    """Publishes one camera's frames: the `DetectionFrame` at once, pose/ball after it.

    At most `depth` frames wait for the worker (`soccer.fabric.worker.BoundedWorker`: when
    it falls that far behind the oldest is dropped and counted; the frame itself always
    goes out)."""

    def __init__(self, port: Bus, camera: int, depth: int = 4, delay_s: float = 0.004) -> None:
        self.bus = port
        self.frame_pub = port.publisher(keys.detections(camera), priority="real_time")
        self.ball_pub = port.publisher(keys.BALL)
        self._pose_pubs: dict[int, Publisher] = {}
        self._worker: BoundedWorker[Any] = BoundedWorker(
            self._send_derived, name="vision-derived", depth=depth, delay_s=delay_s
        )

    @property
    def dropped(self) -> int:
        return self._worker.dropped

    def publish(self, frame: Any) -> None:
        """Put the frame (struct or model), then queue its derived pose/ball messages."""
        self.frame_pub.put(FRAME.encode(frame))
        self._worker.submit(frame)

    def _send_derived(self, frame: Any) -> None:
        poses, ball = derived(frame)
        for p in poses:
            pub = self._pose_pubs.get(p.robot_id)
            if pub is None:
                pub = self._pose_pubs[p.robot_id] = self.bus.publisher(keys.pose(p.robot_id))
            pub.put(POSE.encode(p), attachment=keys.DERIVED)
        if ball is not None:
            self.ball_pub.put(BALL.encode(ball))

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait (bounded) until every queued frame's derived messages are out."""
        return self._worker.flush(timeout_s)

    def close(self, timeout_s: float = 2.0) -> None:
        self._worker.close(timeout_s)
        for p in [self.frame_pub, self.ball_pub, *self._pose_pubs.values()]:
            try:
                p.undeclare()
            except Exception:  # noqa: BLE001 - shutdown path, best effort
                pass
