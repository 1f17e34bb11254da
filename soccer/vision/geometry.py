"""Camera geometry: intrinsics, lens distortion and the field <-> pixel homography.

One JSON format for every camera, real or virtual (written by `calibrate-intrinsics`,
completed by `calibrate-field`, or `CameraModel.virtual(...).save(...)`):

    {"image_size": [W, H], "camera_matrix": 3x3, "dist_coeffs": [k1, k2, p1, p2, k3],
     "rms": px | null, "homography": 3x3 | null, "plane_height_m": 0.07}

`homography` maps field metres (x, y, 1) on the plane `plane_height_m` above the carpet
(default: the robots' top plates, PLANE_HEIGHT_M) to *undistorted* pixels (u, v, 1), both
up to scale. With real intrinsics the homography fixes the camera's 3-D pose, so
points at any other height (the ball's centre, the carpet's lines) are mapped through
`homography_at(height_m)`: no parallax (docs/vision.md, "Heights and parallax").
Pixel coordinates follow OpenCV: the centre of pixel (col, row) is
(u, v) = (col, row). Pure: numpy in, numpy out.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.kernel.field import FIELD, Field

PLANE_HEIGHT_M = 0.07
"""Default height of the homography plane above the carpet: the robots' top plates, m."""


class CalibrationError(ValueError):
    """A calibration file or value that cannot be used; the text says why."""


def _matrix(value: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name}: not numeric ({exc})") from None
    if arr.shape != shape:
        raise CalibrationError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(f"{name}: contains non-finite values")
    return arr


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Resolution, intrinsics, distortion and field->pixel homography of one camera."""

    width: int
    height: int
    camera_matrix: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    dist_coeffs: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))
    homography: NDArray[np.float64] | None = None
    rms: float | None = None
    plane_height_m: float = PLANE_HEIGHT_M
    """Height above the carpet of the plane `homography` maps, m."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_hcache", {})

    # ---- construction -------------------------------------------------------------
    @staticmethod
    def virtual(width: int = 1280, height: int = 1024, fld: Field = FIELD) -> CameraModel:
        """An ideal overhead camera that fits the whole field, square pixels, centred."""
        scale = min(width / fld.length, height / fld.width)  # px per metre
        u0 = (width - scale * fld.length) / 2 - 0.5
        v0 = (height - scale * fld.width) / 2 - 0.5
        # u = u0 + s (x - x_min);  v = v0 + s (y_max - y)   (image rows grow downwards)
        hom = np.array(
            [
                [scale, 0.0, u0 - scale * fld.x_min],
                [0.0, -scale, v0 + scale * fld.y_max],
                [0.0, 0.0, 1.0],
            ]
        )
        f = float(scale) * 2.5  # a plausible focal length; unused without distortion
        k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
        return CameraModel(int(width), int(height), k, np.zeros(5), hom, None)

    @staticmethod
    def mounted(
        width: int = 1280, height: int = 1024, fld: Field = FIELD, camera_height_m: float = 3.0,
        tilt_deg: float = 4.0, roll_deg: float = 1.5, k1: float = -0.08, k2: float = 0.01,
        plane_height_m: float = PLANE_HEIGHT_M, fill: float = 0.97,
    ) -> CameraModel:
        """A real-looking mount: `camera_height_m` above the carpet, pitched by `tilt_deg`
        and rolled by `roll_deg`, radial distortion k1, k2 (barrel for k1 < 0), aimed at
        the field centre with the focal length that fits the field into `fill` of the image.
        """
        t, r = np.radians(tilt_deg), np.radians(roll_deg)
        down = np.diag([1.0, -1.0, -1.0])  # field x, -y, -z as camera x, y, z: looking down
        rx = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
        rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
        rot = rz @ rx @ down
        centre = np.array([(fld.x_min + fld.x_max) / 2, (fld.y_min + fld.y_max) / 2, 0.0])
        # the optical axis meets the carpet at the field centre
        axis = rot.T @ np.array([0.0, 0.0, 1.0])
        cam = centre - axis * (camera_height_m / -axis[2])
        tvec = -rot @ cam
        corners = np.array([[fld.x_min, fld.y_min], [fld.x_max, fld.y_min],
                            [fld.x_max, fld.y_max], [fld.x_min, fld.y_max]])
        pc = np.column_stack([corners, np.zeros(4)]) @ rot.T + tvec
        norm = pc[:, :2] / pc[:, 2:3]
        rr = np.sum(norm**2, axis=1)
        norm = norm * (1 + k1 * rr + k2 * rr**2)[:, None]  # distorted extent
        f = fill * min((width / 2) / np.abs(norm[:, 0]).max(),
                       (height / 2) / np.abs(norm[:, 1]).max())
        k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
        t0 = tvec + rot[:, 2] * plane_height_m
        hom = k @ np.column_stack([rot[:, 0], rot[:, 1], t0])
        return CameraModel(int(width), int(height), k, np.array([k1, k2, 0.0, 0.0, 0.0]),
                           hom / hom[2, 2], None, float(plane_height_m))

    @staticmethod
    def from_dict(d: dict[str, Any]) -> CameraModel:
        if not isinstance(d, dict):
            raise CalibrationError("calibration must be a JSON object")
        try:
            w, h = (int(v) for v in d["image_size"])
        except KeyError:
            raise CalibrationError("missing field image_size") from None
        except (TypeError, ValueError):
            raise CalibrationError("image_size must be [width, height]") from None
        if not (0 < w <= 16384 and 0 < h <= 16384):
            raise CalibrationError(f"image_size out of range: {w}x{h}")
        if "camera_matrix" not in d:
            raise CalibrationError("missing field camera_matrix")
        k = _matrix(d["camera_matrix"], (3, 3), "camera_matrix")
        dist = np.asarray(d.get("dist_coeffs", [0.0] * 5), dtype=float).ravel()
        if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise CalibrationError("dist_coeffs must have 4, 5, 8, 12 or 14 finite values")
        hom = d.get("homography")
        hom_arr = None if hom is None else _matrix(hom, (3, 3), "homography")
        if hom_arr is not None and abs(np.linalg.det(hom_arr)) < 1e-12:
            raise CalibrationError("homography is singular")
        rms = d.get("rms")
        try:
            zp = float(d.get("plane_height_m", PLANE_HEIGHT_M))
        except (TypeError, ValueError):
            raise CalibrationError("plane_height_m must be a number (metres)") from None
        if not (np.isfinite(zp) and -1.0 <= zp <= 1.0):
            raise CalibrationError(f"plane_height_m out of range: {zp}")
        return CameraModel(w, h, k, dist, hom_arr, None if rms is None else float(rms), zp)

    @staticmethod
    def load(path: str | Path, require_field: bool = True) -> CameraModel:
        """Read and validate a calibration JSON; CalibrationError naming the file."""
        try:
            raw = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise CalibrationError(
                f"calibration file {path} does not exist: make it with `soccer-host vision "
                f"calibrate-intrinsics` and `soccer-host vision calibrate-field --out {path}` "
                "(README: 'Containers', 'Real robots'; in compose: ./calibration/camera.json)"
            ) from None
        except OSError as exc:
            raise CalibrationError(f"cannot read calibration {path}: {exc}") from None
        except json.JSONDecodeError as exc:
            raise CalibrationError(f"calibration {path} is not valid JSON: {exc}") from None
        try:
            model = CameraModel.from_dict(raw)
        except CalibrationError as exc:
            raise CalibrationError(f"calibration {path}: {exc}") from None
        if require_field and model.homography is None:
            raise CalibrationError(
                f"calibration {path} has no homography (run `vision calibrate-field`)"
            )
        return model

    def to_dict(self) -> dict[str, Any]:
        return {
            "image_size": [self.width, self.height],
            "camera_matrix": np.asarray(self.camera_matrix).tolist(),
            "dist_coeffs": np.asarray(self.dist_coeffs).ravel().tolist(),
            "rms": self.rms,
            "homography": None if self.homography is None else self.homography.tolist(),
            "plane_height_m": self.plane_height_m,
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    def with_homography(
        self, hom: NDArray[np.float64], plane_height_m: float | None = None
    ) -> CameraModel:
        zp = self.plane_height_m if plane_height_m is None else float(plane_height_m)
        return CameraModel(
            self.width, self.height, self.camera_matrix, self.dist_coeffs, hom, self.rms, zp
        )

    # ---- mapping ---------------------------------------------------------------------
    @property
    def distorted(self) -> bool:
        return bool(np.any(np.asarray(self.dist_coeffs) != 0.0))

    def _hom(self, height_m: float | None = None) -> NDArray[np.float64]:
        if self.homography is None:
            raise CalibrationError("camera has no field homography")
        if height_m is None or height_m == self.plane_height_m:
            return self.homography
        return self.homography_at(height_m)

    def pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(R, t0) of the camera from K and the homography: field point p on the
        homography plane -> camera coordinates R @ (x, y, 0) + t0; None when the
        intrinsics cannot explain the homography (no real camera matrix)."""
        cache: dict[object, object] = self._hcache  # type: ignore[attr-defined]
        if "pose" in cache:
            return cache["pose"]  # type: ignore[return-value]
        out = None
        k = np.asarray(self.camera_matrix, float)
        if self.homography is not None and k[0, 0] > 10 and k[1, 1] > 10:
            m = np.linalg.inv(k) @ self.homography
            n1, n2 = np.linalg.norm(m[:, 0]), np.linalg.norm(m[:, 1])
            cos12 = abs(float(m[:, 0] @ m[:, 1])) / (n1 * n2)
            if 0.9 < n1 / n2 < 1.1 and cos12 < 0.1:  # consistent with a rotation
                lam = 2.0 / (n1 + n2)
                if m[2, 2] * lam < 0:  # the plane is in front of the camera
                    lam = -lam
                r1, r2 = m[:, 0] * lam, m[:, 1] * lam
                u, _s, vt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
                out = (u @ vt, m[:, 2] * lam)
        cache["pose"] = out
        return out

    def homography_at(self, height_m: float) -> NDArray[np.float64]:
        """Field -> undistorted pixel homography of the plane `height_m` above the carpet
        (the calibrated one when the pose is unknown: then there is no parallax model)."""
        cache: dict[object, object] = self._hcache  # type: ignore[attr-defined]
        key = round(float(height_m), 6)
        hit = cache.get(key)
        if hit is not None:
            return hit  # type: ignore[return-value]
        pose = self.pose()
        hom = self._hom()
        if pose is not None:
            rot, t0 = pose
            t = t0 + rot[:, 2] * (float(height_m) - self.plane_height_m)
            hom = np.asarray(self.camera_matrix, float) @ np.column_stack(
                [rot[:, 0], rot[:, 1], t])
            hom = hom / hom[2, 2]
        cache[key] = hom
        return hom

    def field_to_pixel(self, xy: ArrayLike, height_m: float | None = None) -> NDArray[np.float64]:
        """(N, 2) field metres at `height_m` above the carpet (default: the homography
        plane) -> (N, 2) image pixels (with lens distortion applied)."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        uv = _apply_h(self._hom(height_m), pts)
        if self.distorted:
            k = self.camera_matrix
            norm = _apply_h(np.linalg.inv(k), uv)
            obj = np.hstack([norm, np.ones((len(norm), 1))])
            proj, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), k, self.dist_coeffs)
            uv = np.asarray(proj, dtype=float).reshape(-1, 2)
        return uv

    def undistort(self, uv: ArrayLike) -> NDArray[np.float64]:
        """(N, 2) image pixels -> (N, 2) undistorted pixels (identity for an ideal lens)."""
        pts = np.asarray(uv, dtype=float).reshape(-1, 2)
        if self.distorted and len(pts):
            pts = cv2.undistortPoints(
                pts.reshape(-1, 1, 2), self.camera_matrix, self.dist_coeffs, None,
                None, self.camera_matrix, _UNDISTORT_CRITERIA,
            ).reshape(-1, 2)
        return pts

    def pixel_to_field(self, uv: ArrayLike, height_m: float | None = None) -> NDArray[np.float64]:
        """(N, 2) image pixels -> (N, 2) field metres of points `height_m` above the carpet
        (default: the homography plane), undistorting first."""
        return _apply_h(np.linalg.inv(self._hom(height_m)), self.undistort(uv))

    def pixels_per_metre(self) -> float:
        """Mean scale at the image centre (for sizing blobs)."""
        c = self.pixel_to_field([[self.width / 2, self.height / 2]])[0]
        d = self.field_to_pixel([c, c + [0.01, 0.0], c + [0.0, 0.01]])
        return float((np.linalg.norm(d[1] - d[0]) + np.linalg.norm(d[2] - d[0])) / 2 / 0.01)


_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9)


def _apply_h(hom: NDArray[Any], pts: NDArray[Any]) -> NDArray[np.float64]:
    if len(pts) == 0:
        return np.zeros((0, 2))
    p = np.hstack([pts, np.ones((len(pts), 1))]) @ hom.T
    return np.asarray(p[:, :2] / p[:, 2:3])
