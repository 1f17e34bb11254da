"""Colour-marker detector: class image -> blobs -> (id, x, y, theta) and the ball.

Pure: a BGR frame in, detections out (field metres / radians).

1. Coarse pass: the LUT classifies every `stride`-th pixel; the hits, dilated, give
   regions of interest (markers and ball are tens of pixels, the carpet is the rest).
2. Per region: the LUT classifies every pixel, `cv2.connectedComponentsWithStats`
   per colour present gives blobs (area, centroid); centroids go through the camera
   model (undistortion + homography) into field metres.
3. Pattern match (soccer/vision/match.py, any `marker.MarkerSpec`): each team-colour
   blob takes the spot blobs at about the spot distance; the widest gap marks the front;
   a rigid template fit gives x, y, theta and the confidence; spot colours the id.
   Anything ambiguous is reported as an unidentified robot of its team, never guessed.
4. Ball (soccer/vision/ball.py): orange blobs of the ball's size and shape, on the
   field, not on a robot's top, mapped at the ball centre's height; the best one.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.kernel.field import Field
from soccer.vision import marker
from soccer.vision.ball import ball_candidates
from soccer.vision.detections import Blobs, Detections, DetectorParams
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import ColorLut, GainAdaptiveLut
from soccer.vision.match import Match, dedupe, fit_template, match_markers

__all__ = ["Blobs", "ColorDetector", "Detections", "DetectorParams", "Match", "fit_template",
           "match_markers", "merge_boxes"]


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
        ppm = self._ppm = model.pixels_per_metre()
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
        # the second pass looks this far (px) around a team blob: the outer spot edges
        self._reach = int(math.ceil((pattern.spot_distance_m + 2 * pattern.spot_radius_m)
                                    * ppm)) + 2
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
        """Blobs of every class in the regions of interest (`regions`, then `label`)."""
        lut = lut or self.table_for(img)
        boxes, full_cls = self.regions(img, lut)
        return self.label(img, lut, boxes, full_cls)

    def label(
        self, img: NDArray[np.uint8], lut: ColorLut, boxes: list[tuple[int, int, int, int]],
        full_cls: NDArray[np.uint8] | None = None, open_spots: bool = False,
    ) -> Blobs:
        """Blobs of every class in `boxes` (non-overlapping, full-resolution pixels).

        The boxes are packed side by side (one empty column between them) into one
        small canvas, classified with one lookup and labelled with one
        connected-components pass per class group, whatever the number of boxes.
        `open_spots`: a 3x3 morphological opening of the spot colours first, which cuts
        the one- or two-pixel bridges a blurred, dim halo makes between neighbouring
        spots (the second pass, `detect`).
        """
        if not boxes:
            return _no_blobs()
        cls, starts, offs = _packed_classes(img, lut, boxes, full_cls)
        cls_l, area_l, uv_l, wh_l = [], [], [], []
        lo, hi = self.params.min_area_frac, self.params.max_area_frac
        # colours that never touch on a valid field share one labelling pass: the two team
        # colours (centres >= 7.5 cm apart), the two spot colours (>= 14 mm gaps), orange
        for group in _GROUPS:
            first = cls == group[0]
            mask = first | (cls == group[1]) if len(group) > 1 else first
            m8 = mask.view(np.uint8)
            if open_spots and group[0] == marker.GREEN:
                m8 = cv2.morphologyEx(m8, cv2.MORPH_OPEN, self._kernel)
                first = first & m8.view(bool)
            n, labels, stats, cent = cv2.connectedComponentsWithStats(m8, connectivity=8)
            if n <= 1:
                continue
            a = stats[1:, cv2.CC_STAT_AREA].astype(float)
            exp = self._area[group[0]]
            ok = (a >= max(lo * exp, self.params.min_blob_px)) & (a <= hi * exp)
            k = np.full(n - 1, group[0], np.uint8)
            if len(group) > 1:
                frac = np.bincount(labels[first], minlength=n)[1:] / a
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
            return _no_blobs()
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
        lut = self.table_for(img)
        return self.detect_blobs(self.blobs(img, lut), img, lut)

    def detect_blobs(
        self, b: Blobs, img: NDArray[np.uint8] | None = None, lut: ColorLut | None = None,
    ) -> Detections:
        """Blobs -> detections. With the frame (`img`, `lut`), team blobs whose spots did
        not decode get a second pass (`second_pass`)."""
        xy = self.model.pixel_to_field(b.uv) if len(b.uv) else np.zeros((0, 2))
        found, rejected, unknown = match_markers(xy, b.cls, self.params, b.area, self.pattern)
        if img is not None and lut is not None and self.params.second_pass:
            # robots without an id, and team blobs with too few spots to be reported at
            # all (an all-pink marker whose halos merged into one oversized blob)
            used = {f[5] for f in found} | {f[5] for f in unknown}
            lonely: list[Match] = [
                (-1, float(xy[i, 0]), float(xy[i, 1]), math.nan, 0.0, int(i))
                for i in np.flatnonzero(np.isin(b.cls, marker.TEAM_CLASSES)) if int(i) not in used
            ]
            if unknown or lonely:
                b, found, rest, rescued = self.second_pass(img, lut, b, found, unknown + lonely)
                alone = {f[5] for f in lonely}
                unknown = [u for u in rest if u[5] not in alone]
                rejected -= rescued
        found, dropped = dedupe(found)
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


    def second_pass(
        self, img: NDArray[np.uint8], lut: ColorLut, b: Blobs, found: list[Match],
        unknown: list[Match],
    ) -> tuple[Blobs, list[Match], list[Match], int]:
        """Robots seen without an id, once more: around each, label again with the spot
        colours opened (`label(open_spots=True)`, cuts thin bridges) and match again; with
        a light-following table, then also with the tables for 1 and 2 steps more light
        (a dim, blurred spot's halo blends into the plate along the brightness axis, so a
        stricter dark end shrinks it back to the disc). Only robots that were unknown can
        change; new blobs are appended to `b` (the matches index into it). Returns (blobs,
        found, still unknown, how many were rescued)."""
        tables = [lut]
        if isinstance(self.lut, GainAdaptiveLut):
            level = self.lut.light_level(img)
            tables += [self.lut.for_gain(level * (1 + self.lut.step) ** k) for k in (1, 2)]
        # a marker cut by the image border cannot decode, whatever the table
        reach = self._reach
        h, w = img.shape[:2]
        uv = b.uv[[f[5] for f in unknown]]
        inside = ((uv[:, 0] >= reach) & (uv[:, 0] < w - reach) & (uv[:, 1] >= reach)
                  & (uv[:, 1] < h - reach))
        todo = [f for f, ok in zip(unknown, inside, strict=True) if ok]
        cut = [f for f, ok in zip(unknown, inside, strict=True) if not ok]
        rescued = 0
        for table in tables:
            if not todo:
                break
            b, found, todo, n = self._rescue(img, table, b, found, todo)
            rescued += n
        return b, found, todo + cut, rescued

    def _rescue(
        self, img: NDArray[np.uint8], lut: ColorLut, b: Blobs, found: list[Match],
        unknown: list[Match],
    ) -> tuple[Blobs, list[Match], list[Match], int]:
        """One table of `second_pass`."""
        reach = self._reach
        h, w = img.shape[:2]
        boxes = merge_boxes([
            (max(int(u) - reach, 0), max(int(v) - reach, 0), min(int(u) + reach + 1, w),
             min(int(v) + reach + 1, h)) for u, v in b.uv[[f[5] for f in unknown]]
        ])
        b2 = self.label(img, lut, boxes, open_spots=True)
        keep = b2.cls != marker.ORANGE  # the ball's blobs are in `b` already
        if not keep.any():
            return b, found, unknown, 0
        n0 = len(b.cls)
        wh = b.wh if b.wh is not None else np.zeros((n0, 2))
        b2wh = b2.wh if b2.wh is not None else np.zeros((len(b2.cls), 2))
        b = Blobs(np.concatenate([b.cls, b2.cls[keep]]), np.concatenate([b.area, b2.area[keep]]),
                  np.vstack([b.uv, b2.uv[keep]]), np.vstack([wh, b2wh[keep]]))
        xy2 = self.model.pixel_to_field(b.uv[n0:])
        again, _rej, _unk = match_markers(xy2, b.cls[n0:], self.params, b.area[n0:],
                                          self.pattern)
        if not again:
            return b, found, unknown, 0
        at = np.array([f[1:3] for f in unknown])
        still = np.ones(len(unknown), bool)
        for f in again:
            d = np.hypot(*(at - np.array(f[1:3])).T)
            j = int(np.argmin(d))
            if d[j] < 0.01 and still[j] and int(b.cls[n0 + f[5]]) == int(b.cls[unknown[j][5]]):
                still[j] = False
                found.append((f[0], f[1], f[2], f[3], f[4], n0 + f[5]))
        rest = [u for u, s in zip(unknown, still, strict=True) if s]
        return b, found, rest, int((~still).sum())


def _packed_classes(
    img: NDArray[np.uint8], lut: ColorLut, boxes: list[tuple[int, int, int, int]],
    full_cls: NDArray[np.uint8] | None,
) -> tuple[NDArray[np.uint8], NDArray[np.int64], NDArray[np.float64]]:
    """The boxes side by side (one empty column between them) in one class image: (class
    canvas, x start of each box in it, (K, 2) offset from canvas to frame pixels)."""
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
    return cls, starts, offs


def _no_blobs() -> Blobs:
    return Blobs(np.zeros(0, np.uint8), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))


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
