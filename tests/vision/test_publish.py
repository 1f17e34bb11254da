"""Vision's publishing: one detection frame first, the derived pose/ball after it."""

from __future__ import annotations

import numpy as np

from soccer.fabric.bus import keys
from soccer.fabric.memory_bus import MemoryBus
from soccer.fabric.port import Sample
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import Ball, DetectionFrame, Pose, decode
from soccer.vision.detect import Detections
from soccer.vision.publish import FramePublisher, detection_frame


def _det() -> Detections:
    return Detections(
        ids=np.array([4, 1, 4, 9]),
        poses=np.array([[1.0, 2.0, 0.1], [0.5, 0.5, 0.0], [1.1, 2.1, 0.2], [3.0, 0.0, 0.0]]),
        confidence=np.array([0.6, 1.2, 0.9, 0.05]),
        ball=np.array([0.25, -0.5]),
    )


def test_detection_frame_keeps_the_most_confident_per_id_above_the_threshold() -> None:
    f = detection_frame(_det(), 10.0, 10.02, camera=2, frame=77, min_confidence=0.1)
    m = decode(DetectionFrame, codec(DetectionFrame).encode(f))
    assert (m.camera, m.frame, m.t_capture, m.t_sent) == (2, 77, 10.0, 10.02)
    assert {r.robot_id: (r.x, r.confidence) for r in m.robots} == {4: (1.1, 0.9), 1: (0.5, 1.0)}
    assert m.ball is not None and (m.ball.x, m.ball.y) == (0.25, -0.5)
    assert detection_frame(Detections(), 1.0, 1.0, 0, 0).robots == []


def test_the_frame_goes_first_then_its_poses_marked_derived_and_the_ball() -> None:
    bus = MemoryBus()
    got: list[Sample] = []
    bus.subscribe("soccer/**", got.append)
    out = FramePublisher(bus, camera=2)
    out.publish(detection_frame(_det(), 10.0, 10.02, camera=2, frame=77))
    assert out.flush(5)
    out.close()
    assert got[0].key == keys.detections(2) and got[0].attachment is None
    poses = [s for s in got if s.key.endswith("/pose")]
    assert {s.key for s in poses} == {keys.pose(4), keys.pose(1), keys.pose(9)}
    assert all(s.attachment == keys.DERIVED for s in poses)
    p = decode(Pose, next(s.payload for s in poses if s.key == keys.pose(4)))
    assert (p.x, p.t_capture, p.t_sent, p.camera, p.frame, p.confidence) == (
        1.1, 10.0, 10.02, 2, 77, 0.9)
    (b,) = [decode(Ball, s.payload) for s in got if s.key == keys.BALL]
    assert (b.x, b.y, b.frame, b.camera) == (0.25, -0.5, 77, 2)
    assert len(got) == 5
