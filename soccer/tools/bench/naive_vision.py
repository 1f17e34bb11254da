"""The naive baseline for `bench vision`: HSV conversion of the whole frame, then one
`cv2.inRange` and one `cv2.connectedComponentsWithStats` pass per colour.

It feeds the same pattern matcher as the LUT detector, so the two differ only in
how pixels become blobs. Pure.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.vision import marker
from soccer.vision.detect import Blobs, ColorDetector, Detections


def hsv_ranges(
    hue_tol: int = 10, s_min: int = 150, v_min: int = 110
) -> dict[int, tuple[NDArray[np.uint8], NDArray[np.uint8]]]:
    """(lower, upper) HSV bounds per colour class, from the marker colours."""
    out = {}
    for k, name in enumerate(marker.CLASS_NAMES):
        if k == marker.NONE:
            continue
        px = np.array([[marker.COLORS_BGR[name]]], np.uint8)
        h = int(cv2.cvtColor(px, cv2.COLOR_BGR2HSV)[0, 0, 0])
        lo = np.array([max(h - hue_tol, 0), s_min, v_min], np.uint8)
        hi = np.array([min(h + hue_tol, 179), 255, 255], np.uint8)
        out[k] = (lo, hi)
    return out


class NaiveDetector:
    """Same outputs as ColorDetector, built the obvious way (one pass per colour)."""

    def __init__(self, detector: ColorDetector) -> None:
        self.det = detector
        self.ranges = hsv_ranges()

    def blobs(self, img: NDArray[np.uint8]) -> Blobs:
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        prm = self.det.params
        cls_l, area_l, uv_l = [], [], []
        for k, (lo, hi) in self.ranges.items():
            mask = cv2.inRange(hsv, lo, hi)
            n, _, stats, cent = cv2.connectedComponentsWithStats(mask, connectivity=8)
            a = stats[1:n, cv2.CC_STAT_AREA].astype(float)
            exp = self.det.expected_area(k)
            ok = (a >= max(prm.min_area_frac * exp, prm.min_blob_px)) & (
                a <= prm.max_area_frac * exp
            )
            cls_l.append(np.full(int(ok.sum()), k, np.uint8))
            area_l.append(a[ok])
            uv_l.append(cent[1:n][ok])
        return Blobs(np.concatenate(cls_l), np.concatenate(area_l), np.vstack(uv_l))

    def detect(self, img: NDArray[np.uint8]) -> Detections:
        return self.det.detect_blobs(self.blobs(img))
