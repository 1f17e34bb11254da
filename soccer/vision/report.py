"""What one image shows: detections as JSON and as an overlay (`vision detect`, issue 16.5).

Pure: Detections + camera model in, a dict / an image out. Pixels follow OpenCV: the
top-left pixel's centre is (0, 0); field coordinates in metres, theta in radians.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.vision import marker
from soccer.vision.detect import Detections
from soccer.vision.geometry import CameraModel

_TEAM = {marker.BLUE: "blue", marker.YELLOW: "yellow"}
_DRAW = {"blue": (255, 160, 40), "yellow": (0, 230, 255)}


def _r(v: float, nd: int = 4) -> float:
    return round(float(v), nd)


def detections_json(det: Detections, pattern: marker.MarkerSpec) -> dict[str, Any]:
    """{"ball": null | {"pixel", "field"}, "robots": [{"team", "id", "pixel", "field",
    "theta", "confidence"}], "balls": every plausible candidate}."""
    robots: list[dict[str, Any]] = []
    for rid, pose, conf, uv in zip(det.ids, det.poses, det.confidence, det.robot_uv,
                                   strict=True):
        team = "blue" if int(rid) < pattern.ids_per_team else "yellow"
        robots.append({"team": team, "id": int(rid), "pixel": [_r(uv[0], 2), _r(uv[1], 2)],
                       "field": [_r(pose[0]), _r(pose[1])], "theta": _r(pose[2]),
                       "confidence": _r(conf, 3)})
    for team, pose, conf, uv in zip(det.unknown_team, det.unknown_poses,
                                    det.unknown_confidence, det.unknown_uv, strict=True):
        robots.append({"team": _TEAM.get(int(team), "unknown"), "id": None,
                       "pixel": [_r(uv[0], 2), _r(uv[1], 2)],
                       "field": [_r(pose[0]), _r(pose[1])],
                       "theta": None if math.isnan(pose[2]) else _r(pose[2]),
                       "confidence": _r(conf, 3)})
    ball = None
    if det.ball is not None and det.ball_uv is not None:
        ball = {"pixel": [_r(det.ball_uv[0], 2), _r(det.ball_uv[1], 2)],
                "field": [_r(det.ball[0]), _r(det.ball[1])]}
    return {"ball": ball, "robots": robots,
            "balls": [{"field": [_r(c[0]), _r(c[1])], "size_ratio": _r(c[2], 3)}
                      for c in det.balls]}


def draw_overlay(
    img: NDArray[np.uint8], report: dict[str, Any], model: CameraModel,
    pattern: marker.MarkerSpec,
) -> NDArray[np.uint8]:
    """A copy of `img` with every robot (circle, heading, id or "?") and the ball drawn."""
    out = img.copy()
    ppm = model.pixels_per_metre()
    r_px = max(4, int(round(pattern.plate_size_m / 2 * ppm)))
    for rb in report["robots"]:
        u, v = (int(round(c)) for c in rb["pixel"])
        col = _DRAW.get(rb["team"], (200, 200, 200))
        cv2.circle(out, (u, v), r_px, col, 2, cv2.LINE_AA)
        if rb["theta"] is not None:
            x, y = rb["field"]
            tip = model.field_to_pixel([[x + 1.2 * pattern.plate_size_m / 2 * math.cos(
                rb["theta"]), y + 1.2 * pattern.plate_size_m / 2 * math.sin(rb["theta"])]])[0]
            cv2.line(out, (u, v), (int(tip[0]), int(tip[1])), col, 2, cv2.LINE_AA)
        label = "?" if rb["id"] is None else str(rb["id"])
        cv2.putText(out, label, (u + r_px, v - r_px), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 2, cv2.LINE_AA)
        cv2.putText(out, label, (u + r_px, v - r_px), cv2.FONT_HERSHEY_SIMPLEX, 0.5, col, 1,
                    cv2.LINE_AA)
    if report["ball"] is not None:
        u, v = (int(round(c)) for c in report["ball"]["pixel"])
        rb_px = max(3, int(round(marker.BALL_RADIUS_M * ppm)) + 3)
        cv2.circle(out, (u, v), rb_px, (0, 0, 255), 2, cv2.LINE_AA)
    return out
