"""Colour-marker detection on rendered frames: accuracy, ids, robustness."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.simbot.camera import Renderer, RenderParams
from soccer.tools.bench.naive_vision import NaiveDetector
from soccer.tools.bench.vision import accuracy, make_scene
from soccer.vision import marker
from soccer.vision.detect import ColorDetector, fit_template
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import marker_lut

MODEL = CameraModel.virtual(1280, 1024)
LUT = marker_lut()
DET = ColorDetector(MODEL, LUT)
REND = Renderer(MODEL, RenderParams())


def test_accuracy_on_seeded_noisy_frames() -> None:
    """Must-show 1 on a seeded subset (the 1000-frame run is `bench vision`)."""
    s = accuracy(frames=40, seed=11)
    assert s["visible_robots"] > 40 * 19
    assert s["missed_visible"] == 0
    assert s["wrong_id"] == 0
    assert s["pos_err_p95_mm"] <= 5.0
    assert s["heading_err_p95_deg"] <= 1.5
    assert s["ball_missed"] == 0 and s["ball_err_p95_mm"] < 5.0


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-0.9, 2.9), y=st.floats(-0.5, 2.5), theta=st.floats(-math.pi, math.pi),
    rid=st.integers(0, marker.MAX_ID), seed=st.integers(0, 2**16),
)
def test_any_single_robot_pose_and_id(x: float, y: float, theta: float, rid: int,
                                      seed: int) -> None:
    img = REND.render([[x, y, theta]], [rid], None, np.random.default_rng(seed))
    det = DET.detect(img)
    assert det.ids.tolist() == [rid]
    assert np.hypot(det.poses[0, 0] - x, det.poses[0, 1] - y) < 0.003
    err = (det.poses[0, 2] - theta + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) < math.radians(2.0)
    assert 0.0 < det.confidence[0] <= 1.0
    assert det.ball is None


def test_id_codec_round_trip_and_rejects() -> None:
    for rid in range(marker.MAX_ID + 1):
        team, spots = marker.encode_id(rid)
        assert marker.decode_id(team, spots) == rid
    with pytest.raises(ValueError):
        marker.encode_id(32)
    with pytest.raises(ValueError):
        marker.decode_id(marker.BLUE, [marker.GREEN, marker.ORANGE, marker.GREEN, marker.GREEN])


def test_fit_template_recovers_a_rigid_motion() -> None:
    t = marker.template_points()
    th = 0.7
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    pts = t @ rot.T + [1.0, -0.5]
    x, y, theta, rms = fit_template(pts[None])[0]
    assert np.allclose([x, y, theta], [1.0, -0.5, th]) and rms < 1e-12


def test_empty_and_partly_visible_frames_never_give_a_wrong_id() -> None:
    rng = np.random.default_rng(3)
    blank = REND.render(np.zeros((0, 3)), [], None, rng)
    det = DET.detect(blank)
    assert len(det.ids) == 0 and det.ball is None
    # robots straddling the image border: detected with the right id, or not at all
    for k in range(20):
        x = -1.0 + 0.01 * (k - 5)
        img = REND.render([[x, 1.0, 0.3 * k]], [k], None, rng)
        d = DET.detect(img)
        assert d.ids.tolist() in ([], [k])


def test_rejects_frames_of_the_wrong_shape_or_type() -> None:
    with pytest.raises(ValueError, match="640x480"):
        DET.detect(np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(ValueError):
        DET.detect(np.zeros((1024, 1280), np.uint8))
    with pytest.raises(ValueError):
        DET.detect(np.zeros((1024, 1280, 3), np.float32))  # type: ignore[arg-type]


def test_naive_pipeline_finds_the_same_robots() -> None:
    rng = np.random.default_rng(5)
    sc = make_scene(rng, edge_robots=0)
    img = REND.render(sc.poses, sc.ids, sc.ball, rng)
    fast, naive = DET.detect(img), NaiveDetector(DET).detect(img)
    assert sorted(fast.ids.tolist()) == sorted(sc.ids.tolist())
    assert sorted(naive.ids.tolist()) == sorted(sc.ids.tolist())
    assert naive.ball is not None and np.hypot(*(naive.ball - sc.ball)) < 0.005


def test_overlapping_regions_do_not_duplicate_blobs() -> None:
    """Two robots close together: their padded regions overlap (seen in 2 of 1000 frames)."""
    from soccer.vision.detect import merge_boxes

    assert merge_boxes([(0, 0, 10, 10), (5, 5, 20, 20), (30, 30, 40, 40)]) == [
        (0, 0, 20, 20), (30, 30, 40, 40)]
    rng = np.random.default_rng(0)
    for k in range(12):
        a = 0.3 * k
        poses = [[1.0, 1.0, a], [1.0 + 0.08 * math.cos(a), 1.0 + 0.08 * math.sin(a), -a]]
        det = DET.detect(REND.render(poses, [21, 3], None, rng))
        assert sorted(det.ids.tolist()) == [3, 21]


def test_lens_distortion_is_undone_before_the_field_mapping() -> None:
    """Frames from a barrel-distorted camera: poses still right (centroids undistorted)."""
    base = CameraModel.virtual(1280, 1024)
    k = np.array([[1100.0, 0, 640], [0, 1100.0, 512], [0, 0, 1]])
    model = CameraModel(1280, 1024, k, np.array([-0.12, 0.03, 0.0, 0.0, 0.0]), base.homography)
    rend = Renderer(model, RenderParams(lighting_gradient=0.0))
    det = ColorDetector(model, LUT)
    naive_geom = ColorDetector(base, LUT)  # ignores the lens
    rng = np.random.default_rng(9)
    sc = make_scene(rng, edge_robots=0)
    img = rend.render(sc.poses, sc.ids, None, rng)
    got, wrong = det.detect(img), naive_geom.detect(img)
    assert sorted(got.ids.tolist()) == sorted(sc.ids.tolist())
    err = [np.hypot(*(got.poses[i, :2] - sc.poses[list(sc.ids).index(r), :2]))
           for i, r in enumerate(got.ids)]
    assert max(err) < 0.003
    far = [np.hypot(*(wrong.poses[i, :2] - sc.poses[list(sc.ids).index(r), :2]))
           for i, r in enumerate(wrong.ids)]
    assert max(far) > 0.01  # without undistortion the corners are centimetres off
