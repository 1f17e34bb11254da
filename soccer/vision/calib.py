"""Calibration: intrinsics from pattern photos, field homography from known points.

Pure functions over images/arrays; the CLI (soccer/tools/cli/vision.py) reads files and writes
the calibration JSON (soccer/vision/geometry.py format).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.vision.geometry import CalibrationError, CameraModel


@dataclass(frozen=True)
class Pattern:
    kind: str  # "chessboard" | "acircles" | "circles"
    cols: int
    rows: int
    spacing: float = 1.0
    """Square size / circle spacing in your unit (intrinsics do not depend on it)."""

    @staticmethod
    def parse(spec: str, spacing: float = 1.0) -> Pattern:
        """'chessboard:9x6' (inner corners), 'acircles:4x11', 'circles:7x6'."""
        m = re.fullmatch(r"(chessboard|acircles|circles):(\d+)x(\d+)", spec.strip())
        if not m:
            raise CalibrationError(
                f"bad pattern {spec!r}: use chessboard:COLSxROWS, acircles:COLSxROWS "
                "or circles:COLSxROWS"
            )
        return Pattern(m.group(1), int(m.group(2)), int(m.group(3)), spacing)

    @property
    def size(self) -> tuple[int, int]:
        return (self.cols, self.rows)

    def object_points(self) -> NDArray[np.float32]:
        """(cols*rows, 3) board coordinates in OpenCV's detection order."""
        pts = []
        for i in range(self.rows):
            for j in range(self.cols):
                if self.kind == "acircles":
                    pts.append(((2 * j + i % 2) * self.spacing, i * self.spacing, 0.0))
                else:
                    pts.append((j * self.spacing, i * self.spacing, 0.0))
        return np.array(pts, np.float32)

    def find(self, gray: NDArray[np.uint8]) -> NDArray[np.float32] | None:
        """Image points of the pattern, sub-pixel refined, or None if not found."""
        if self.kind == "chessboard":
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            ok, corners = cv2.findChessboardCorners(gray, self.size, flags=flags)
            if not ok:
                return None
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
            corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), crit)
            return np.asarray(corners, np.float32)
        flag = (
            cv2.CALIB_CB_ASYMMETRIC_GRID if self.kind == "acircles" else cv2.CALIB_CB_SYMMETRIC_GRID
        )
        ok, centres = cv2.findCirclesGrid(gray, self.size, flags=flag)
        if not ok:
            ok, centres = cv2.findCirclesGrid(
                cv2.bitwise_not(gray), self.size, flags=flag
            )  # light circles on a dark board
        return np.asarray(centres, np.float32) if ok else None


@dataclass
class IntrinsicsResult:
    model: CameraModel
    used: list[int]
    """Indices of the images where the pattern was found."""
    per_view_rms: list[float]


def calibrate_intrinsics(
    images: Sequence[NDArray[np.uint8]], pattern: Pattern, min_views: int = 5
) -> IntrinsicsResult:
    """cv2.calibrateCamera over the views where the pattern is found."""
    obj, img_pts, used = [], [], []
    size: tuple[int, int] | None = None
    for i, im in enumerate(images):
        gray = np.asarray(im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY), np.uint8)
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif (gray.shape[1], gray.shape[0]) != size:
            raise CalibrationError(
                f"image {i} is {gray.shape[1]}x{gray.shape[0]}, the first is {size[0]}x{size[1]}"
            )
        pts = pattern.find(gray)
        if pts is not None:
            obj.append(pattern.object_points())
            img_pts.append(pts)
            used.append(i)
    if size is None or len(used) < min_views:
        raise CalibrationError(
            f"pattern {pattern.kind}:{pattern.cols}x{pattern.rows} found in {len(used)} of "
            f"{len(images)} images; need at least {min_views}"
        )
    rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img_pts, size, None, None)
    per_view = []
    for o, p, r, t in zip(obj, img_pts, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(o, r, t, k, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((proj - p) ** 2, axis=2)))))
    model = CameraModel(size[0], size[1], np.asarray(k, float),
                        np.asarray(dist, float).ravel(), None, float(rms))
    return IntrinsicsResult(model, used, per_view)


def calibrate_field(
    model: CameraModel, pixels: NDArray[np.float64], field_xy: NDArray[np.float64]
) -> tuple[CameraModel, float]:
    """Homography field -> undistorted pixels from >= 4 correspondences.

    Returns the model with the homography and the RMS reprojection error in metres.
    """
    px = np.asarray(pixels, float).reshape(-1, 2)
    fx = np.asarray(field_xy, float).reshape(-1, 2)
    if len(px) < 4 or len(px) != len(fx):
        raise CalibrationError(f"need >= 4 matching point pairs, got {len(px)} and {len(fx)}")
    und = px
    if model.distorted:
        und = cv2.undistortPoints(
            px.reshape(-1, 1, 2), model.camera_matrix, model.dist_coeffs, P=model.camera_matrix
        ).reshape(-1, 2)
    hom, _ = cv2.findHomography(fx, und, 0)
    if hom is None:
        raise CalibrationError("points are degenerate (collinear?): no homography")
    out = model.with_homography(np.asarray(hom, float))
    err = out.pixel_to_field(px) - fx
    return out, float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


@dataclass
class LineLensResult:
    model: CameraModel
    """Intrinsics guess (principal point at the centre) with the fitted k1, k2."""
    rms_before_px: float
    rms_after_px: float
    """RMS distance of the clicked points from their straight lines, px."""


def _line_rms(pts_list: list[NDArray[np.float64]]) -> float:
    res = []
    for p in pts_list:
        q = p - p.mean(axis=0)
        res.append(np.linalg.svd(q, compute_uv=False)[-1] ** 2 / len(p))
    return float(np.sqrt(np.mean(res)))


def distortion_from_lines(
    lines: Sequence[NDArray[np.float64]], width: int, height: int,
    focal_px: float | None = None, k2: bool = True,
) -> LineLensResult:
    """Radial distortion from points clicked along straight field lines (issue 16.6).

    Lines straight on the field are straight in an ideal image; k1 (and k2) are fitted so
    that the undistorted points of each line lie on one straight line (least squares of
    the point-to-line distances). Without intrinsics the principal point is taken at the
    image centre and the focal length as `focal_px` (default: the larger image side); the
    k's are relative to it, which is all the undistortion needs.
    """
    from scipy.optimize import least_squares

    pts = [np.asarray(p, float).reshape(-1, 2) for p in lines]
    pts = [p for p in pts if len(p) >= 3]
    if len(pts) < 2 or sum(len(p) for p in pts) < 10:
        raise CalibrationError("need >= 2 lines of >= 3 points each (>= 10 points)")
    f = float(focal_px or max(width, height))
    k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])

    def undist(ks: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        d = np.array([ks[0], ks[1] if k2 else 0.0, 0.0, 0.0, 0.0])
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-10)
        return [np.asarray(cv2.undistortPoints(p.reshape(-1, 1, 2), k, d, None, None, k, crit),
                           float).reshape(-1, 2) for p in pts]

    def residuals(ks: NDArray[np.float64]) -> NDArray[np.float64]:
        out = []
        for q in undist(ks):
            c = q - q.mean(axis=0)
            _u, _s, vt = np.linalg.svd(c, full_matrices=False)
            out.append(c @ vt[-1])  # signed distances from the best line
        return np.concatenate(out)

    x0 = np.zeros(2)
    fit = least_squares(residuals, x0, bounds=([-1.0, -1.0], [1.0, 1.0]), x_scale=0.1)
    ks = fit.x
    dist = np.array([ks[0], ks[1] if k2 else 0.0, 0.0, 0.0, 0.0])
    model = CameraModel(int(width), int(height), k, dist)
    return LineLensResult(model, _line_rms(pts), _line_rms(undist(ks)))
