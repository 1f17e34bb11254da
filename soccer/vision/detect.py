"""Colour-marker detector: class image -> blobs -> (id, x, y, theta) and the ball.

Pure: a BGR frame in, detections out (field metres / radians).

1. Coarse pass: the LUT classifies every `stride`-th pixel; the hits, dilated, give
   regions of interest (markers and ball are tens of pixels, the carpet is the rest).
2. Per region: the LUT classifies every pixel, `cv2.connectedComponentsWithStats`
   per colour present gives blobs (area, centroid); centroids go through the camera
   model (undistortion + homography) into field metres.
3. Pattern match (any `marker.MarkerSpec`): each team-colour blob takes the spot blobs
   at about the spot distance; exactly n_spots are needed. Sorted by angle, the widest
   gap marks the front, which fixes the correspondence; a 2-D least-squares rigid fit
   of the template (centre + spots) gives x, y, theta, and its residual the confidence.
   Spot colours give the id. Anything ambiguous gets no id, never a guessed one: it is
   reported as an unidentified robot of its team (theta when the fit was good).
4. Ball (soccer/vision/ball.py): orange blobs of the ball's size and shape, on the
   field, not on a robot's top, mapped at the ball centre's height; the best one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.kernel.field import Field
from soccer.kernel.kinematics import wrap_angle
from soccer.vision import marker
from soccer.vision.ball import ball_candidates
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import ColorLut, GainAdaptiveLut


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
    min_spots_unknown: int = 2
    """A team-colour blob with fewer spots around it is not reported as a robot at all."""
    ball_field_margin_m: float = 0.10
    """A ball farther than this outside the field is clutter, not the ball."""


@dataclass
class Detections:
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(K, 3) x, y (m), theta (rad, (-pi, pi])."""
    confidence: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ball: NDArray[np.float64] | None = None
    """(2,) metres or None."""
    ball_confidence: float = 0.0
    balls: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(B, 3) every plausible ball candidate: x, y (m, at the ball centre's height), score
    (best first); `ball` is the first, a tracker may pick another (soccer/vision/ball.py)."""
    rejected: int = 0
    """Team blobs that did not give a valid marker."""
    unknown_team: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    """(U,) team colour class (marker.BLUE / marker.YELLOW) of robots seen without an id."""
    unknown_poses: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(U, 3) x, y (m), theta (rad, NaN when the spots do not fix the heading)."""
    unknown_confidence: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ball_uv: NDArray[np.float64] | None = None
    """(2,) pixel of `ball`."""
    robot_uv: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    """(K, 2) pixel of each identified robot's centre patch."""
    unknown_uv: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass
class Blobs:
    cls: NDArray[np.uint8]
    area: NDArray[np.float64]
    uv: NDArray[np.float64]
    """(K, 2) pixel centroids."""
    wh: NDArray[np.float64] | None = None
    """(K, 2) bounding-box width and height, px."""


def fit_template(
    points: NDArray[np.float64], pattern: marker.MarkerSpec = marker.PROJECT
) -> NDArray[np.float64]:
    """Rigid 2-D fits of pattern.template_points() to `points` (K, n+1, 2), same order.

    Returns (K, 4): x, y, theta, rms residual (metres / radians), vectorised over K.
    """
    t = pattern.template_points()
    pts = np.asarray(points, float).reshape(-1, len(t), 2)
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


Match = tuple[int, float, float, float, float, int]
"""(id or -1, x, y, theta (NaN = unknown), confidence, team blob index)."""


def match_markers(
    blobs_xy: NDArray[np.float64],
    blobs_cls: NDArray[np.uint8],
    params: DetectorParams,
    blobs_area: NDArray[np.float64] | None = None,
    pattern: marker.MarkerSpec = marker.PROJECT,
) -> tuple[list[Match], int, list[Match]]:
    """Blobs in field metres -> identified [(id, x, y, theta, confidence, blob)], the
    rejected count, and the team blobs without an id [(-1, x, y, theta | NaN, conf, blob)]
    (theta when the spots fixed the heading but their colours are no code)."""
    team_idx = np.flatnonzero(np.isin(blobs_cls, marker.TEAM_CLASSES))
    spot_idx = np.flatnonzero(np.isin(blobs_cls, marker.SPOT_CLASSES))
    area = np.ones(len(blobs_cls)) if blobs_area is None else blobs_area
    n_spots = pattern.n_spots
    unknown: list[Match] = []
    if not len(team_idx):
        return [], 0, unknown
    lo = pattern.spot_distance_m * (1 - params.spot_dist_tol)
    hi = pattern.spot_distance_m * (1 + params.spot_dist_tol)
    centres = blobs_xy[team_idx]
    spots_xy = blobs_xy[spot_idx]
    dist = np.linalg.norm(centres[:, None] - spots_xy[None], axis=2)  # (T, S)
    near_all = (dist >= lo) & (dist <= hi)
    keep_t, keep_s = [], []
    for row, ti in enumerate(team_idx):
        near = np.flatnonzero(near_all[row])
        if len(near) < n_spots:
            if len(near) >= params.min_spots_unknown:  # a robot, but which one is not known
                unknown.append((-1, *(float(v) for v in blobs_xy[ti]), math.nan, 0.0, int(ti)))
            continue
        if len(near) > n_spots:  # a fragment: keep the largest n, the fit judges
            near = near[np.argsort(-area[spot_idx[near]], kind="stable")[:n_spots]]
        keep_t.append(ti)
        keep_s.append(spot_idx[near])
    if not keep_t:
        return [], len(team_idx), unknown
    ti_arr = np.array(keep_t)
    si = np.array(keep_s)  # (K, n) blob indices
    c = blobs_xy[ti_arr]
    rel = blobs_xy[si] - c[:, None]
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    order = np.argsort(ang, axis=1)
    ang_sorted = np.take_along_axis(ang, order, axis=1)
    gaps = np.diff(np.concatenate([ang_sorted, ang_sorted[:, :1] + 2 * np.pi], axis=1), axis=1)
    widest = np.argmax(gaps, axis=1)
    second = np.sort(gaps, axis=1)[:, -2]
    clear_front = gaps.max(axis=1) - second >= math.radians(params.min_gap_margin_deg)
    # the spot after the widest gap (counter-clockwise) is the pattern's first spot
    k = (widest[:, None] + 1 + np.arange(n_spots)[None]) % n_spots
    seq = np.take_along_axis(order, k, axis=1)
    si = np.take_along_axis(si, seq, axis=1)
    pts = np.concatenate([c[:, None], blobs_xy[si]], axis=1)
    fits = fit_template(pts, pattern)
    rms = fits[:, 3]
    conf = np.exp(-((rms / params.residual_scale_m) ** 2))
    good = (rms <= params.max_residual_m) & clear_front
    pink = blobs_cls[si] == marker.PINK
    code = pattern.code_table[(pink << np.arange(n_spots)).sum(axis=1)]
    team = blobs_cls[ti_arr]
    out: list[Match] = []
    for j in np.flatnonzero(~good):
        tb = int(ti_arr[j])
        unknown.append((-1, *(float(v) for v in blobs_xy[tb]), math.nan, 0.0, tb))
    for j in np.flatnonzero(good):
        x, y, th = (float(v) for v in fits[j, :3])
        if code[j] < 0:  # geometry fine, colours no code: team and heading, no id
            unknown.append((-1, x, y, th, float(conf[j]), int(ti_arr[j])))
            continue
        rid = marker.TEAM_CLASSES.index(int(team[j])) * pattern.ids_per_team + int(code[j])
        out.append((rid, x, y, th, float(conf[j]), int(ti_arr[j])))
    return out, len(team_idx) - len(out), unknown


_GROUPS = ((marker.BLUE, marker.YELLOW), (marker.GREEN, marker.PINK), (marker.ORANGE,))


class ColorDetector:
    """Detects colour markers and the ball in frames of one calibrated camera."""

    def __init__(
        self, model: CameraModel, lut: ColorLut | GainAdaptiveLut,
        params: DetectorParams | None = None, pattern: marker.MarkerSpec = marker.PROJECT,
        fld: Field | None = None,
    ) -> None:
        """`lut`: a fixed table, or a GainAdaptiveLut that follows the frame's light level.
        `pattern`: the marker spec (blob gates and template follow from it). `fld`: the
        field the ball must lie on (None: anywhere in view)."""
        self.model = model
        self.lut = lut
        self.params = params or DetectorParams()
        self.pattern = pattern
        self.field = fld
        ppm = model.pixels_per_metre()
        self._area = {
            c: math.pi * (r * ppm) ** 2
            for c, r in (
                (marker.BLUE, pattern.center_radius_m),
                (marker.YELLOW, pattern.center_radius_m),
                (marker.GREEN, pattern.spot_radius_m),
                (marker.PINK, pattern.spot_radius_m),
                (marker.ORANGE, marker.BALL_RADIUS_M),
            )
        }
        # regions grow by about half a spot beyond the coarse hits
        self._pad = int(math.ceil(max(0.012, 0.75 * pattern.spot_radius_m) * ppm)) + 2
        spot_px = 2 * pattern.spot_radius_m * ppm
        self.stride = self.params.stride or int(np.clip(spot_px / math.sqrt(2), 1, 4))
        self._kernel = np.ones((3, 3), np.uint8)

    def expected_area(self, cls: int) -> float:
        """Expected blob area of a colour class at this camera's scale, px."""
        return self._area[cls]

    # ---- stage 1 + 2 ---------------------------------------------------------------
    def table_for(self, img: NDArray[np.uint8]) -> ColorLut:
        """The colour table for this frame (fixed, or chosen for its light level)."""
        lut = self.lut
        return lut.for_frame(img) if isinstance(lut, GainAdaptiveLut) else lut

    def regions(
        self, img: NDArray[np.uint8], lut: ColorLut | None = None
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
        cls = (lut or self.table_for(img)).classify(sub)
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

    def blobs(self, img: NDArray[np.uint8], lut: ColorLut | None = None) -> Blobs:
        """Blobs of every class in the regions of interest.

        The regions are packed side by side (one empty column between them) into one
        small canvas, classified with one lookup and labelled with one
        connected-components pass per class, whatever the number of regions.
        """
        lut = lut or self.table_for(img)
        boxes, full_cls = self.regions(img, lut)
        if not boxes:
            return Blobs(np.zeros(0, np.uint8), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
        ch = max(y1 - y0 for _x0, y0, _x1, y1 in boxes)
        widths = np.array([x1 - x0 + 1 for x0, _y0, x1, _y1 in boxes])
        starts = np.concatenate([[0], np.cumsum(widths)[:-1]])
        cw = int(widths.sum())
        if full_cls is None:
            canvas = np.zeros((ch, cw, 3), np.uint8)
            for (x0, y0, x1, y1), sx in zip(boxes, starts, strict=True):
                canvas[: y1 - y0, sx : sx + x1 - x0] = img[y0:y1, x0:x1]
            cls = lut.classify(canvas)
        else:
            cls = np.zeros((ch, cw), np.uint8)
            for (x0, y0, x1, y1), sx in zip(boxes, starts, strict=True):
                cls[: y1 - y0, sx : sx + x1 - x0] = full_cls[y0:y1, x0:x1]
        offs = np.array([(x0 - sx, y0) for (x0, y0, _x1, _y1), sx in zip(boxes, starts,
                                                                          strict=True)], float)
        cls_l, area_l, uv_l, wh_l = [], [], [], []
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
            wh_l.append(stats[1:][ok][:, [cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT]].astype(float))
        if not cls_l:
            return Blobs(np.zeros(0, np.uint8), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
        return Blobs(np.concatenate(cls_l), np.concatenate(area_l), np.vstack(uv_l),
                     np.vstack(wh_l))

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
        found, rejected, unknown = match_markers(xy, b.cls, self.params, b.area, self.pattern)
        found, dropped = _dedupe(found)
        unknown += [(-1, *f[1:]) for f in dropped]
        det = Detections(rejected=rejected + len(dropped))
        if found:
            det.ids = np.array([f[0] for f in found], np.int64)
            det.poses = np.array([f[1:4] for f in found], float)
            det.confidence = np.array([f[4] for f in found], float)
            det.robot_uv = b.uv[[f[5] for f in found]]
        if unknown:
            det.unknown_team = np.array([int(b.cls[f[5]]) for f in unknown], np.int64)
            det.unknown_poses = np.array([f[1:4] for f in unknown], float)
            det.unknown_confidence = np.array([f[4] for f in unknown], float)
            det.unknown_uv = b.uv[[f[5] for f in unknown]]
        robots = np.vstack([det.poses[:, :2], det.unknown_poses[:, :2]])
        cand, idx = ball_candidates(
            self.model, b, self._area[marker.ORANGE], robots,
            self.pattern.plate_size_m / 2, self.field, self.params.ball_field_margin_m,
        )
        det.balls = cand
        if len(cand):
            det.ball = cand[0, :2].copy()
            det.ball_uv = b.uv[idx[0]].copy()
            det.ball_confidence = float(min(1.0, cand[0, 2]))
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


def _dedupe(found: list[Match]) -> tuple[list[Match], list[Match]]:
    """Same marker seen from two overlapping regions -> once; same id far apart -> no id
    for either (returned second: a robot is there, which one is not known)."""
    if len({f[0] for f in found}) == len(found):
        return found, []
    by_id: dict[int, list[Match]] = {}
    for f in found:
        by_id.setdefault(f[0], []).append(f)
    out: list[Match] = []
    dropped: list[Match] = []
    for fs in by_id.values():
        xy = np.array([f[1:3] for f in fs])
        if np.all(np.linalg.norm(xy - xy[0], axis=1) < 0.01):
            out.append(max(fs, key=lambda f: f[4]))
        else:
            dropped += fs
    return out, dropped
