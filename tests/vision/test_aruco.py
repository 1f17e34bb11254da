"""ArUco alternative: printed markers rendered by the virtual camera, detected by id."""

from __future__ import annotations

import numpy as np
import pytest

from host.field import Field
from simbot.camera import Renderer, RenderParams
from vision.aruco import ArucoMarkerDetector, dictionary
from vision.geometry import CameraModel


def test_aruco_markers_give_id_position_and_heading() -> None:
    # a close-up camera (1280 px over 1 m) so the 4x4 cells are several pixels wide
    model = CameraModel.virtual(1280, 1024, Field(0.0, 1.0, 0.0, 0.8))
    rend = Renderer(model, RenderParams(marker="aruco", blur_sigma_px=0.6))
    rng = np.random.default_rng(0)
    poses = np.array([[0.2, 0.2, 0.3], [0.5, 0.4, -2.0], [0.8, 0.6, 1.5], [0.3, 0.6, 3.0]])
    ids = np.array([3, 17, 31, 0])
    det = ArucoMarkerDetector(model).detect(rend.render(poses, ids, None, rng))
    assert sorted(det.ids.tolist()) == sorted(ids.tolist())
    for rid, pose in zip(det.ids, det.poses, strict=True):
        truth = poses[list(ids).index(rid)]
        assert np.hypot(*(pose[:2] - truth[:2])) < 0.002
        assert abs((pose[2] - truth[2] + np.pi) % (2 * np.pi) - np.pi) < np.radians(1.5)
    assert np.all(det.confidence > 0.5)


def test_aruco_bad_dictionary_and_frame_size() -> None:
    with pytest.raises(ValueError, match="unknown ArUco dictionary"):
        dictionary("DICT_NOPE")
    det = ArucoMarkerDetector(CameraModel.virtual(640, 480))
    with pytest.raises(ValueError, match="calibration"):
        det.detect(np.zeros((100, 100, 3), np.uint8))
