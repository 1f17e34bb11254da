"""Heights and parallax (issue 14.13): a tilted, distorted camera 3 m up maps every point
at its own height; the ball is found where it lies, not 2-4 cm off."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.kernel.field import FIELD
from soccer.simbot.camera import Renderer, RenderParams
from soccer.tools.bench.vision import SCENARIOS, accuracy
from soccer.vision import marker
from soccer.vision.detect import ColorDetector
from soccer.vision.geometry import CalibrationError, CameraModel
from soccer.vision.lut import GainAdaptiveLut

MOUNTED = CameraModel.mounted(1280, 1024)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(FIELD.x_min, FIELD.x_max), y=st.floats(FIELD.y_min, FIELD.y_max),
       z=st.floats(0.0, 0.15))
def test_homography_at_height_matches_a_pinhole_projection(x: float, y: float, z: float) -> None:
    """field_to_pixel at height z equals OpenCV's projection of the 3-D point (x, y, z)."""
    rot, t0 = MOUNTED.pose()  # type: ignore[misc]
    tvec = t0 - rot[:, 2] * MOUNTED.plane_height_m
    rvec, _ = cv2.Rodrigues(rot)
    proj, _ = cv2.projectPoints(np.array([[x, y, z]]), rvec, tvec, MOUNTED.camera_matrix,
                                MOUNTED.dist_coeffs)
    uv = MOUNTED.field_to_pixel([[x, y]], z)
    assert np.allclose(uv, proj.reshape(1, 2), atol=1e-6)
    back = MOUNTED.pixel_to_field(uv, z)
    assert np.allclose(back, [[x, y]], atol=1e-6)


def test_mounted_camera_is_tilted_distorted_and_sees_the_field() -> None:
    rot, t0 = MOUNTED.pose()  # type: ignore[misc]
    cam = -rot.T @ (t0 - rot[:, 2] * MOUNTED.plane_height_m)
    assert 2.9 < cam[2] < 3.1  # 3 m above the carpet
    tilt = math.degrees(math.acos(-rot[2, 2]))
    assert 3.0 < tilt < 6.0 and MOUNTED.distorted
    corners = [[FIELD.x_min, FIELD.y_min], [FIELD.x_max, FIELD.y_max]]
    uv = MOUNTED.field_to_pixel(corners, 0.0)
    assert np.all(uv >= 0) and np.all(uv < [1280, 1024])


def test_ball_is_mapped_at_its_own_height() -> None:
    det = ColorDetector(MOUNTED, GainAdaptiveLut(), fld=FIELD)
    rend = Renderer(MOUNTED, RenderParams())
    rng = np.random.default_rng(4)
    for ball in ([FIELD.x_min + 0.1, FIELD.y_min + 0.1], [2.8, 2.4], [1.0, 1.0], [-0.8, 2.4]):
        img = rend.render(np.zeros((0, 3)), [], ball, rng)
        d = det.detect(img)
        assert d.ball is not None and d.ball_uv is not None
        assert np.hypot(*(d.ball - ball)) < 0.003
        # the old mapping (through the plate-height homography) is off by centimetres
        flat = MOUNTED.pixel_to_field(d.ball_uv)[0]
        if abs(ball[0] - 1.0) > 0.5:
            assert np.hypot(*(flat - ball)) > 0.015


def test_tilted_bench_scenario_ball_and_robots() -> None:
    s = accuracy(frames=15, seed=5, **SCENARIOS["tilted"])  # type: ignore[arg-type]
    assert s["missed_visible"] == 0 and s["wrong_id"] == 0
    assert s["ball_missed"] == 0 and s["ball_err_p95_mm"] <= 5.0
    assert s["pos_err_p95_mm"] <= 5.0 and s["heading_err_p95_deg"] <= 1.5


def test_calibration_json_keeps_the_plane_height(tmp_path) -> None:
    p = tmp_path / "cam.json"
    MOUNTED.save(p)
    back = CameraModel.load(p)
    assert back.plane_height_m == pytest.approx(MOUNTED.plane_height_m)
    xy = [[0.3, 0.4]]
    assert np.allclose(back.field_to_pixel(xy, 0.0215), MOUNTED.field_to_pixel(xy, 0.0215))
    d = MOUNTED.to_dict()
    d["plane_height_m"] = "high"
    with pytest.raises(CalibrationError, match="plane_height_m"):
        CameraModel.from_dict(d)


def test_no_intrinsics_means_no_parallax_model() -> None:
    """A homography without a camera matrix cannot say where the camera is: the ball is
    then mapped through the calibrated plane, as before (and documented)."""
    flat = CameraModel(1280, 1024, homography=CameraModel.virtual().homography)
    assert flat.pose() is None
    uv = [[400.0, 300.0]]
    assert np.allclose(flat.pixel_to_field(uv, marker.BALL_RADIUS_M), flat.pixel_to_field(uv))
