"""Colour-marker detector: class image -> blobs -> (id, x, y, theta) and the ball.

Pure: a BGR frame in, detections out (field metres / radians).

1. Coarse pass: the LUT classifies every `stride`-th pixel; the hits, dilated, give
   regions of interest (markers and ball are tens of pixels, the carpet is the rest).
2. Per region: the LUT classifies every pixel, `cv2.connectedComponentsWithStats`
   per colour present gives blobs (area, centroid); centroids go through the camera
   model (undistortion + homography) into field metres.
3. Pattern match: each team-colour blob takes the spot blobs at about the spot
   distance; exactly four are needed. Sorted by angle, the widest gap marks the
   front, which fixes the correspondence; a 2-D least-squares rigid fit of the
   template (centre + 4 spots) gives x, y, theta, and its residual the confidence.
   Spot colours give the id. Anything ambiguous is dropped, never guessed.
4. Ball: the largest orange blob of plausible size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.kernel.kinematics import wrap_angle
from soccer.vision import marker
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import ColorLut


@dataclass(frozen=True)
class DetectorParams:
    stride: int = 0
    """Coarse-pass pixel step; 0 = from the camera scale (a spot always hits the grid)."""
    min_area_frac: float = 0.4
    max_area_frac: float = 3.0
    """Blob areas accepted, as fractions of the expected area at the camera's scale."""
    min_blob_px: float = 6.0
    """Absolute floor on blob area: colours of smaller blobs are not trusted."""
    spot_dist_tol: float = 0.35
    """Spot distance accepted: SPOT_DISTANCE_M * (1 +- tol)."""
    max_residual_m: float = 0.004
    """RMS residual of the template fit above which a match is rejected."""
    min_gap_margin_deg: float = 10.0
    """The front gap must be this much wider than any other (design: 114 vs 90 deg)."""
    residual_scale_m: float = 0.0015
    """confidence = exp(-(rms / scale)**2)."""


@dataclass
class Detections:
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(K, 3) x, y (m), theta (rad, (-pi, pi])."""
    confidence: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ball: NDArray[np.float64] | None = None
    """(2,) metres or None."""
    ball_confidence: float = 0.0
    rejected: int = 0
    """Team blobs that did not give a valid marker."""


@dataclass
class Blobs:
    cls: NDArray[np.uint8]
    area: NDArray[np.float64]
    uv: NDArray[np.float64]
    """(K, 2) pixel centroids."""


def fit_template(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rigid 2-D fits of marker.template_points() to `points` (K, 5, 2), same order.

    Returns (K, 4): x, y, theta, rms residual (metres / radians), vectorised over K.
    """
    pts = np.asarray(points, float).reshape(-1, 5, 2)
    t = marker.template_points()
    ta = t - t.mean(0)
    pm = pts.mean(axis=1)
    pa = pts - pm[:, None]
    s = np.sum(ta[:, 0] * pa[..., 1] - ta[:, 1] * pa[..., 0], axis=1)
    c = np.sum(ta[:, 0] * pa[..., 0] + ta[:, 1] * pa[..., 1], axis=1)
    th = np.arctan2(s, c)
    cos, sin = np.cos(th), np.sin(th)
    rot = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (K, 2, 2)
    trans = pm - np.einsum("kij,j->ki", rot, t.mean(0))
    model = np.einsum("kij,nj->kni", rot, t) + trans[:, None]
    rms = np.sqrt(np.mean(np.sum((pts - model) ** 2, axis=2), axis=1))
    return np.column_stack([trans, wrap_angle(th), rms])


def match_markers(
    blobs_xy: NDArray[np.float64],
    blobs_cls: NDArray[np.uint8],
    params: DetectorParams,
    blobs_area: NDArray[np.float64] | None = None,
) -> tuple[list[tuple[int, float, float, float, float]], int]:
    """Blobs in field metres -> [(id, x, y, theta, confidence)], rejected count."""
    team_idx = np.flatnonzero(np.isin(blobs_cls, marker.TEAM_CLASSES))
    spot_idx = np.flatnonzero(np.isin(blobs_cls, marker.SPOT_CLASSES))
    area = np.ones(len(blobs_cls)) if blobs_area is None else blobs_area
    rejected = 0
    if not len(team_idx):
        return [], 0
    lo = marker.SPOT_DISTANCE_M * (1 - params.spot_dist_tol)
    hi = marker.SPOT_DISTANCE_M * (1 + params.spot_dist_tol)
    centres = blobs_xy[team_idx]
    spots_xy = blobs_xy[spot_idx]
    dist = np.linalg.norm(centres[:, None] - spots_xy[None], axis=2)  # (T, S)
    near_all = (dist >= lo) & (dist <= hi)
    keep_t, keep_s = [], []
    for row, ti in enumerate(team_idx):
        near = np.flatnonzero(near_all[row])
        if len(near) < marker.N_SPOTS:
            rejected += 1
            continue
        if len(near) > marker.N_SPOTS:  # a fragment: keep the largest four, the fit judges
            near = near[np.argsort(-area[spot_idx[near]], kind="stable")[: marker.N_SPOTS]]
        keep_t.append(ti)
        keep_s.append(spot_idx[near])
    if not keep_t:
        return [], rejected
    ti_arr = np.array(keep_t)
    si = np.array(keep_s)  # (K, 4) blob indices
    c = blobs_xy[ti_arr]
    rel = blobs_xy[si] - c[:, None]
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    order = np.argsort(ang, axis=1)
    ang_sorted = np.take_along_axis(ang, order, axis=1)
    gaps = np.diff(np.concatenate([ang_sorted, ang_sorted[:, :1] + 2 * np.pi], axis=1), axis=1)
    widest = np.argmax(gaps, axis=1)
    second = np.sort(gaps, axis=1)[:, -2]
    clear_front = gaps.max(axis=1) - second >= math.radians(params.min_gap_margin_deg)
    # the spot after the widest gap (counter-clockwise) is the front-left one
    k = (widest[:, None] + 1 + np.arange(marker.N_SPOTS)[None]) % marker.N_SPOTS
    seq = np.take_along_axis(order, k, axis=1)
    si = np.take_along_axis(si, seq, axis=1)
    pts = np.concatenate([c[:, None], blobs_xy[si]], axis=1)
    fits = fit_template(pts)
    out: list[tuple[int, float, float, float, float]] = []
    for j in range(len(ti_arr)):
        x, y, th, rms = (float(v) for v in fits[j])
        if rms > params.max_residual_m or not clear_front[j]:
            rejected += 1
            continue
        try:
            rid = marker.decode_id(int(blobs_cls[ti_arr[j]]), [int(v) for v in blobs_cls[si[j]]])
        except ValueError:
            rejected += 1
            continue
        out.append((rid, x, y, th, math.exp(-((rms / params.residual_scale_m) ** 2))))
    return out, rejected


_GROUPS = ((marker.BLUE, marker.YELLOW), (marker.GREEN, marker.PINK), (marker.ORANGE,))


class ColorDetector:
    """Detects colour markers and the ball in frames of one calibrated camera."""

    def __init__(
        self, model: CameraModel, lut: ColorLut, params: DetectorParams | None = None
    ) -> None:
        self.model = model
        self.lut = lut
        self.params = params or DetectorParams()
        ppm = model.pixels_per_metre()
        self._area = {
            c: math.pi * (r * ppm) ** 2
            for c, r in (
                (marker.BLUE, marker.CENTER_RADIUS_M),
                (marker.YELLOW, marker.CENTER_RADIUS_M),
                (marker.GREEN, marker.SPOT_RADIUS_M),
                (marker.PINK, marker.SPOT_RADIUS_M),
                (marker.ORANGE, marker.BALL_RADIUS_M),
            )
        }
        self._pad = int(math.ceil(0.012 * ppm)) + 2
        spot_px = 2 * marker.SPOT_RADIUS_M * ppm
        self.stride = self.params.stride or int(np.clip(spot_px / math.sqrt(2), 1, 4))
        self._kernel = np.ones((3, 3), np.uint8)

    def expected_area(self, cls: int) -> float:
        """Expected blob area of a colour class at this camera's scale, px."""
        return self._area[cls]

    # ---- stage 1 + 2 ---------------------------------------------------------------
    def regions(
        self, img: NDArray[np.uint8]
    ) -> tuple[list[tuple[int, int, int, int]], NDArray[np.uint8] | None]:
        """(x0, y0, x1, y1) full-resolution boxes around anything that is not NONE.

        Also returns the coarse class image when the stride is 1 (it is then the full one).
        """
        s = self.stride
        h, w = img.shape[:2]
        if s == 1:
            sub = img
        else:  # nearest-neighbour decimation: a regular grid with a step of at most `s` px
            sub = np.asarray(cv2.resize(img, ((w + s - 1) // s, (h + s - 1) // s),
                                        interpolation=cv2.INTER_NEAREST), np.uint8)
        sx, sy = w / sub.shape[1], h / sub.shape[0]
        cls = self.lut.classify(sub)
        mask = cv2.dilate((cls != marker.NONE).view(np.uint8), self._kernel)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        pad = self._pad
        boxes = []
        for cnt in contours:
            x, y, bw, bh = cv2.boundingRect(cnt)
            x0, y0 = max(int(x * sx) - pad, 0), max(int(y * sy) - pad, 0)
            x1 = min(int(math.ceil((x + bw) * sx)) + pad, w)
            y1 = min(int(math.ceil((y + bh) * sy)) + pad, h)
            boxes.append((x0, y0, x1, y1))
        return merge_boxes(boxes), (cls if s == 1 else None)

    def blobs(self, img: NDArray[np.uint8]) -> Blobs:
        """Blobs of every class in the regions of interest.

        The regions are packed side by side (one empty column between them) into one
        small canvas, classified with one lookup and labelled with one
        connected-components pass per class, whatever the number of regions.
        """
        boxes, full_cls = self.regions(img)
        if not boxes:
            return Blobs(np.zeros(0, np.uint8), np.zeros(0), np.zeros((0, 2)))
        ch = max(y1 - y0 for _x0, y0, _x1, y1 in boxes)
        widths = np.array([x1 - x0 + 1 for x0, _y0, x1, _y1 in boxes])
        starts = np.concatenate([[0], np.cumsum(widths)[:-1]])
        cw = int(widths.sum())
        if full_cls is None:
            canvas = np.zeros((ch, cw, 3), np.uint8)
            for (x0, y0, x1, y1), sx in zip(boxes, starts, strict=True):
                canvas[: y1 - y0, sx : sx + x1 - x0] = img[y0:y1, x0:x1]
            cls = self.lut.classify(canvas)
        else:
            cls = np.zeros((ch, cw), np.uint8)
            for (x0, y0, x1, y1), sx in zip(boxes, starts, strict=True):
                cls[: y1 - y0, sx : sx + x1 - x0] = full_cls[y0:y1, x0:x1]
        offs = np.array([(x0 - sx, y0) for (x0, y0, _x1, _y1), sx in zip(boxes, starts,
                                                                          strict=True)], float)
        cls_l, area_l, uv_l = [], [], []
        lo, hi = self.params.min_area_frac, self.params.max_area_frac
        # colours that never touch on a valid field share one labelling pass: the two team
        # colours (centres >= 7.5 cm apart), the two spot colours (>= 14 mm gaps), orange
        for group in _GROUPS:
            mask = cls == group[0]
            if len(group) > 1:
                mask |= cls == group[1]
            n, labels, stats, cent = cv2.connectedComponentsWithStats(
                mask.view(np.uint8), connectivity=8
            )
            if n <= 1:
                continue
            a = stats[1:, cv2.CC_STAT_AREA].astype(float)
            exp = self._area[group[0]]
            ok = (a >= max(lo * exp, self.params.min_blob_px)) & (a <= hi * exp)
            k = np.full(n - 1, group[0], np.uint8)
            if len(group) > 1:
                frac = np.bincount(labels[cls == group[0]], minlength=n)[1:] / a
                k[frac <= 0.2] = group[1]
                ok &= (frac >= 0.8) | (frac <= 0.2)  # a mixed blob is not trusted
            if not ok.any():
                continue
            c = cent[1:][ok]
            which = np.searchsorted(starts, c[:, 0], side="right") - 1
            cls_l.append(k[ok])
            area_l.append(a[ok])
            uv_l.append(c + offs[which])
        if not cls_l:
            return Blobs(np.zeros(0, np.uint8), np.zeros(0), np.zeros((0, 2)))
        return Blobs(np.concatenate(cls_l), np.concatenate(area_l), np.vstack(uv_l))

    # ---- stage 3 + 4 -----------------------------------------------------------------
    def detect(self, img: NDArray[np.uint8]) -> Detections:
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"expected an (H, W, 3) uint8 BGR image, got {img.shape} {img.dtype}")
        if img.shape[:2] != (self.model.height, self.model.width):
            raise ValueError(
                f"frame is {img.shape[1]}x{img.shape[0]}, calibration is "
                f"{self.model.width}x{self.model.height}"
            )
        return self.detect_blobs(self.blobs(img))

    def detect_blobs(self, b: Blobs) -> Detections:
        xy = self.model.pixel_to_field(b.uv) if len(b.uv) else np.zeros((0, 2))
        found, rejected = match_markers(xy, b.cls, self.params, b.area)
        found = _dedupe(found)
        det = Detections(rejected=rejected)
        if found:
            det.ids = np.array([f[0] for f in found], np.int64)
            det.poses = np.array([f[1:4] for f in found], float)
            det.confidence = np.array([f[4] for f in found], float)
        balls = np.flatnonzero(b.cls == marker.ORANGE)
        if len(balls):
            best = balls[int(np.argmax(b.area[balls]))]
            det.ball = xy[best].copy()
            det.ball_confidence = float(min(1.0, b.area[best] / self._area[marker.ORANGE]))
        return det


def merge_boxes(boxes: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Union overlapping (x0, y0, x1, y1) boxes until none overlap (a pixel in one box only,
    so no blob is counted twice)."""
    out = list(boxes)
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    out[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out


def _dedupe(
    found: list[tuple[int, float, float, float, float]],
) -> list[tuple[int, float, float, float, float]]:
    """Same marker seen from two overlapping regions -> once; same id far apart -> drop."""
    by_id: dict[int, list[tuple[int, float, float, float, float]]] = {}
    for f in found:
        by_id.setdefault(f[0], []).append(f)
    out = []
    for fs in by_id.values():
        xy = np.array([f[1:3] for f in fs])
        if np.all(np.linalg.norm(xy - xy[0], axis=1) < 0.01):
            out.append(max(fs, key=lambda f: f[4]))
    return out
