"""ArUco alternative marker: printed square markers, `cv2.aruco.ArucoDetector`.

Marker id = robot id. The marker's printed top edge points along the robot's
heading. ARUCO_SIZE_M is the black square (inside a white quiet zone filling the
70 mm top plate). Pure: frame in, Detections out.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.vision.detect import Detections
from soccer.vision.geometry import CameraModel

ARUCO_DICT = "DICT_4X4_50"
ARUCO_SIZE_M = 0.056
"""Side of the black marker square; the white plate around it is 70 mm."""


def dictionary(name: str = ARUCO_DICT) -> cv2.aruco.Dictionary:
    if not name.startswith("DICT_") or not hasattr(cv2.aruco, name):
        raise ValueError(f"unknown ArUco dictionary {name!r}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def marker_image(robot_id: int, px: int = 60, name: str = ARUCO_DICT) -> NDArray[np.uint8]:
    """The printable marker (grey, px x px, black border included)."""
    return np.asarray(cv2.aruco.generateImageMarker(dictionary(name), int(robot_id), px), np.uint8)


class ArucoMarkerDetector:
    def __init__(self, model: CameraModel, name: str = ARUCO_DICT, max_id: int = 31) -> None:
        self.model = model
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self.detector = cv2.aruco.ArucoDetector(dictionary(name), params)
        self.max_id = max_id

    def detect(self, img: NDArray[np.uint8]) -> Detections:
        if img.shape[:2] != (self.model.height, self.model.width):
            raise ValueError(
                f"frame is {img.shape[1]}x{img.shape[0]}, calibration is "
                f"{self.model.width}x{self.model.height}"
            )
        gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        corners, ids, rejected = self.detector.detectMarkers(gray)
        det = Detections(rejected=len(rejected))
        if ids is None or not len(ids):
            return det
        out_ids, poses, conf = [], [], []
        seen: dict[int, int] = {}
        for c, i in zip(corners, ids.ravel(), strict=True):
            rid = int(i)
            if rid > self.max_id:
                continue
            xy = self.model.pixel_to_field(c.reshape(4, 2))  # TL, TR, BR, BL (image order)
            fwd = (xy[0] + xy[1]) / 2 - (xy[2] + xy[3]) / 2
            centre = xy.mean(axis=0)
            side = np.linalg.norm(xy - np.roll(xy, 1, axis=0), axis=1)
            err = float(np.max(np.abs(side - ARUCO_SIZE_M)) / ARUCO_SIZE_M)
            seen[rid] = seen.get(rid, 0) + 1
            out_ids.append(rid)
            poses.append((centre[0], centre[1], float(np.arctan2(fwd[1], fwd[0]))))
            conf.append(float(np.clip(1.0 - 2.0 * err, 0.0, 1.0)))
        keep = [k for k, rid in enumerate(out_ids) if seen[rid] == 1]  # duplicates: drop
        det.ids = np.array([out_ids[k] for k in keep], np.int64)
        det.poses = np.array([poses[k] for k in keep], float).reshape(-1, 3)
        det.confidence = np.array([conf[k] for k in keep], float)
        return det
