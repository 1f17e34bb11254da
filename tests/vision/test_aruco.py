"""ArUco alternative: printed markers rendered by the virtual camera, detected by id."""

from __future__ import annotations

import numpy as np
import pytest

from soccer.kernel.field import Field
from soccer.simbot.camera import Renderer, RenderParams
from soccer.vision.aruco import ArucoMarkerDetector, dictionary
from soccer.vision.geometry import CameraModel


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


def test_service_with_aruco_markers_from_an_image_folder(router_endpoint: str, session,
                                                         tmp_path) -> None:
    import threading

    import cv2

    from soccer.fabric import bus
    from soccer.fabric.bus import keys
    from soccer.kernel.messages import Pose
    from soccer.vision.service import VisionSettings, main
    from tests.conftest import wait_until

    model = CameraModel.virtual(1280, 1024, Field(0.0, 1.0, 0.0, 0.8))
    cal = tmp_path / "closeup.json"
    model.save(cal)
    frames = tmp_path / "frames"
    frames.mkdir()
    rend = Renderer(model, RenderParams(marker="aruco"))
    cv2.imwrite(str(frames / "0.png"),
                rend.render([[0.3, 0.3, 0.5], [0.7, 0.5, -1.0]], [5, 9], None,
                            np.random.default_rng(1)))
    got: list[Pose] = []
    sub = bus.subscribe(session, keys.ALL_POSES, Pose, lambda _k, m: got.append(m))
    stop = threading.Event()
    t = threading.Thread(target=main, daemon=True, kwargs={
        "settings": VisionSettings(connect=[router_endpoint], source=f"dir:{frames}", loop=True,
                                   fps=20.0, marker="aruco", calibration=cal),
        "stop": stop, "duration_s": 30})
    t.start()
    assert wait_until(lambda: {p.robot_id for p in list(got)} == {5, 9}, 20)
    stop.set()
    t.join(20)
    sub.undeclare()
    p5 = next(p for p in got if p.robot_id == 5)
    assert abs(p5.x - 0.3) < 0.003 and abs(p5.y - 0.3) < 0.003 and abs(p5.theta - 0.5) < 0.03
