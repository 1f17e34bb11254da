"""Camera geometry: intrinsics, lens distortion and the field <-> pixel homography.

One JSON format for every camera, real or virtual (written by `calibrate-intrinsics`,
completed by `calibrate-field`, or `CameraModel.virtual(...).save(...)`):

    {"image_size": [W, H], "camera_matrix": 3x3, "dist_coeffs": [k1, k2, p1, p2, k3],
     "rms": px | null, "homography": 3x3 | null}

`homography` maps field metres (x, y, 1) to *undistorted* pixels (u, v, 1), both
up to scale. Pixel coordinates follow OpenCV: the centre of pixel (col, row) is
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
        return CameraModel(w, h, k, dist, hom_arr, None if rms is None else float(rms))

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
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    def with_homography(self, hom: NDArray[np.float64]) -> CameraModel:
        return CameraModel(
            self.width, self.height, self.camera_matrix, self.dist_coeffs, hom, self.rms
        )

    # ---- mapping ---------------------------------------------------------------------
    @property
    def distorted(self) -> bool:
        return bool(np.any(np.asarray(self.dist_coeffs) != 0.0))

    def _hom(self) -> NDArray[np.float64]:
        if self.homography is None:
            raise CalibrationError("camera has no field homography")
        return self.homography

    def field_to_pixel(self, xy: ArrayLike) -> NDArray[np.float64]:
        """(N, 2) field metres -> (N, 2) image pixels (with lens distortion applied)."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        uv = _apply_h(self._hom(), pts)
        if self.distorted:
            k = self.camera_matrix
            norm = _apply_h(np.linalg.inv(k), uv)
            obj = np.hstack([norm, np.ones((len(norm), 1))])
            proj, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), k, self.dist_coeffs)
            uv = np.asarray(proj, dtype=float).reshape(-1, 2)
        return uv

    def pixel_to_field(self, uv: ArrayLike) -> NDArray[np.float64]:
        """(N, 2) image pixels -> (N, 2) field metres (undistorting first)."""
        pts = np.asarray(uv, dtype=float).reshape(-1, 2)
        if self.distorted and len(pts):
            pts = cv2.undistortPoints(
                pts.reshape(-1, 1, 2), self.camera_matrix, self.dist_coeffs, P=self.camera_matrix
            ).reshape(-1, 2)
        return _apply_h(np.linalg.inv(self._hom()), pts)

    def pixels_per_metre(self) -> float:
        """Mean scale at the image centre (for sizing blobs)."""
        c = self.pixel_to_field([[self.width / 2, self.height / 2]])[0]
        d = self.field_to_pixel([c, c + [0.01, 0.0], c + [0.0, 0.01]])
        return float((np.linalg.norm(d[1] - d[0]) + np.linalg.norm(d[2] - d[0])) / 2 / 0.01)


def _apply_h(hom: NDArray[Any], pts: NDArray[Any]) -> NDArray[np.float64]:
    if len(pts) == 0:
        return np.zeros((0, 2))
    p = np.hstack([pts, np.ones((len(pts), 1))]) @ hom.T
    return np.asarray(p[:, :2] / p[:, 2:3])
