"""Dim light and blur (issue 14.14), the ball is the ball (16.4), robots without an id
(16.3)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from soccer.kernel.field import FIELD
from soccer.kernel.messages import UnidentifiedRobots, decode, encode
from soccer.simbot.camera import Renderer, RenderParams
from soccer.tools.bench.vision import SCENARIOS, accuracy
from soccer.vision import marker
from soccer.vision.ball import BallTracker, ball_candidates
from soccer.vision.detect import Blobs, ColorDetector
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import GainAdaptiveLut, marker_lut
from soccer.vision.service import unidentified_message

MODEL = CameraModel.virtual(1280, 1024)


@pytest.mark.parametrize("scenario", ["dim", "blur"])
def test_dim_light_and_blur(scenario: str) -> None:
    s = accuracy(frames=25, seed=21, **SCENARIOS[scenario])  # type: ignore[arg-type]
    assert s["missed_visible"] <= 0.01 * s["visible_robots"]
    assert s["wrong_id"] == 0
    assert s["pos_err_p95_mm"] <= 5.0 and s["heading_err_p95_deg"] <= 1.5
    assert s["ball_missed"] == 0 and s["ball_err_p95_mm"] <= 5.0


def test_light_level_picks_a_table_for_the_frame() -> None:
    lut = GainAdaptiveLut()
    bright = Renderer(MODEL, RenderParams()).background
    dim = Renderer(MODEL, RenderParams(light_gain=0.45)).background
    assert lut.for_frame(bright) is lut.base
    table = lut.for_frame(dim)
    assert table is not lut.base and lut.for_frame(dim) is table  # built once, cached
    # pink in the darkest corner of a dim hall: lost by the default table, kept by this one
    pink = (np.array(marker.COLORS_BGR["pink"]) * 0.45 * 0.78).astype(np.uint8)
    assert table.classify(pink.reshape(1, 1, 3))[0, 0] == marker.PINK
    assert lut.base.classify(pink.reshape(1, 1, 3))[0, 0] == marker.NONE


def _blobs(rows: list[tuple[int, float, float, float, float, float]]) -> Blobs:
    a = np.array(rows, float).reshape(-1, 6)
    return Blobs(a[:, 0].astype(np.uint8), a[:, 1], a[:, 2:4], a[:, 4:6])


def test_ball_candidates_size_shape_field_and_robots() -> None:
    det = ColorDetector(MODEL, marker_lut(), fld=FIELD)
    exp = det.expected_area(marker.ORANGE)
    side = math.sqrt(exp / 0.785)
    on_field = MODEL.field_to_pixel([[1.0, 1.0], [2.0, 0.5], [0.2, 2.0]], marker.BALL_RADIUS_M)
    b = _blobs([
        (marker.ORANGE, exp, *on_field[0], side, side),        # the ball
        (marker.ORANGE, exp, *on_field[1], side * 4, side / 4),  # a streak
        (marker.ORANGE, exp, *on_field[2], side, side),        # on a robot's plate
    ])
    robots = np.array([[0.21, 2.01]])
    cand, idx = ball_candidates(MODEL, b, exp, robots, 0.035, FIELD)
    assert idx.tolist() == [0] and np.allclose(cand[0, :2], [1.0, 1.0])
    # off the field (a model whose view is larger than the field)
    wide = CameraModel.virtual(1280, 1024, fld=type(FIELD)(-3.0, 5.0, -2.0, 4.0))
    far = wide.field_to_pixel([[4.5, 3.5]], marker.BALL_RADIUS_M)[0]
    cand, _ = ball_candidates(wide, _blobs([(marker.ORANGE, exp, *far, side, side)]), exp,
                              np.zeros((0, 2)), 0.035, FIELD)
    assert len(cand) == 0


def test_a_pink_spot_never_becomes_the_ball() -> None:
    """The SSL spots are ball-sized; painted orange (a brightness shift) they are still on
    a robot's top, so the ball stays the real one."""
    rend = Renderer(MODEL, RenderParams(pattern="ssl2010", pixel_noise_std=0.0))
    det = ColorDetector(MODEL, marker_lut(), pattern=marker.SSL2010, fld=FIELD)
    img = rend.render([[0.5, 0.5, 0.3]], [3], [2.0, 1.5], np.random.default_rng(0))
    spot = MODEL.field_to_pixel([[0.5 + 0.065 * math.cos(0.3 + math.radians(57.4)),
                                  0.5 + 0.065 * math.sin(0.3 + math.radians(57.4))]])[0]
    cv2.circle(img, (int(spot[0]), int(spot[1])), 8, marker.COLORS_BGR["orange"], -1)
    d = det.detect(img)
    assert d.ball is not None and np.hypot(*(d.ball - [2.0, 1.5])) < 0.005
    assert all(np.hypot(*(c[:2] - [0.5, 0.5])) > 0.05 for c in d.balls)


def test_tracker_takes_the_nearest_candidate_to_its_prediction() -> None:
    tr = BallTracker()
    assert tr.update(np.array([[1.0, 1.0, 1.0]]), 0.0) is not None
    tr.update(np.array([[1.02, 1.0, 1.0]]), 0.01)  # moving +x at 2 m/s
    # a better-sized candidate far away loses against the one where the ball must be
    pick = tr.update(np.array([[2.5, 0.2, 1.0], [1.04, 1.0, 0.8]]), 0.02)
    assert pick is not None and np.allclose(pick, [1.04, 1.0])
    assert tr.update(np.zeros((0, 3)), 0.03) is None
    # lost for longer than lost_after_s: the best candidate again
    pick = tr.update(np.array([[2.5, 0.2, 1.0], [1.1, 1.0, 0.8]]), 1.0)
    assert pick is not None and np.allclose(pick, [2.5, 0.2])


def test_a_robot_with_a_hidden_spot_is_reported_without_id() -> None:
    rend = Renderer(MODEL, RenderParams())
    det = ColorDetector(MODEL, marker_lut(), fld=FIELD)
    poses = np.array([[0.5, 0.5, 0.0], [1.5, 1.5, 1.0], [2.5, 0.2, -2.0]])
    img = rend.render(poses, [3, 20, 7], None, np.random.default_rng(2))
    # cover robot 20's front-left spot with the plate colour (tape, a cable, a hand)
    off = marker.spot_offsets()[0]
    c, s = math.cos(1.0), math.sin(1.0)
    spot = MODEL.field_to_pixel([[1.5 + c * off[0] - s * off[1], 1.5 + s * off[0] + c * off[1]]])
    cv2.circle(img, tuple(int(v) for v in spot[0]), 5, marker.BACKGROUND_BGR["plate"], -1)
    d = det.detect(img)
    assert sorted(d.ids.tolist()) == [3, 7]
    assert d.unknown_team.tolist() == [marker.YELLOW]
    assert np.hypot(*(d.unknown_poses[0, :2] - [1.5, 1.5])) < 0.005
    msg = unidentified_message(d, 10.0, 10.01, 0, 5)
    assert msg is not None and msg.robots[0].team == "yellow" and msg.robots[0].theta is None
    back = decode(UnidentifiedRobots, encode(msg))
    assert back == msg
    assert unidentified_message(det.detect(rend.render(poses[:1], [3], None,
                                                       np.random.default_rng(3))),
                                1.0, 1.0, 0, 0) is None
