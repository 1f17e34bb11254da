"""Camera geometry: field <-> pixel round trips (with distortion), file validation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.vision.geometry import CalibrationError, CameraModel

DISTORTED = CameraModel(
    1280, 1024,
    np.array([[1000.0, 0, 640], [0, 1000.0, 512], [0, 0, 1]]),
    np.array([-0.2, 0.08, 0.001, -0.001, 0.0]),
    CameraModel.virtual(1280, 1024).homography,
)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-1.0, 3.0), y=st.floats(-0.6, 2.6))
def test_pixel_field_round_trip_with_distortion(x: float, y: float) -> None:
    for model in (CameraModel.virtual(1280, 1024), DISTORTED):
        uv = model.field_to_pixel([[x, y]])
        back = model.pixel_to_field(uv)
        assert np.allclose(back, [[x, y]], atol=1e-5)


def test_virtual_camera_is_centred_square_pixels() -> None:
    m = CameraModel.virtual(1280, 1024)
    assert m.pixels_per_metre() == pytest.approx(320.0)
    corners = m.field_to_pixel([[-1.0, 2.6], [3.0, -0.6]])
    assert np.allclose(corners, [[-0.5, -0.5], [1279.5, 1023.5]])
    m2 = CameraModel.virtual(640, 480)  # letterboxed: 150 px/m both ways
    assert m2.pixels_per_metre() == pytest.approx(150.0)


@pytest.mark.parametrize(
    "data, message",
    [
        ([], "JSON object"),
        ({"camera_matrix": np.eye(3).tolist()}, "image_size"),
        ({"image_size": [0, 5], "camera_matrix": np.eye(3).tolist()}, "out of range"),
        ({"image_size": [10, 10], "camera_matrix": [[1, 2, 3]]}, "shape"),
        ({"image_size": [10, 10], "camera_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, "x"]]},
         "numeric"),
        ({"image_size": [10, 10], "camera_matrix": np.eye(3).tolist(), "dist_coeffs": [1, 2]},
         "dist_coeffs"),
        ({"image_size": [10, 10], "camera_matrix": np.eye(3).tolist(),
          "homography": np.zeros((3, 3)).tolist()}, "singular"),
    ],
)
def test_invalid_calibrations_say_why(tmp_path, data: object, message: str) -> None:
    p = tmp_path / "c.json"
    p.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=message):
        CameraModel.load(p)
    p.write_text('{"image_size": [10, 10], "camera_matrix": [[NaN, 0, 0], [0, 1, 0], [0, 0, 1]]}')
    with pytest.raises(CalibrationError, match="non-finite"):
        CameraModel.load(p)
