"""The virtual overhead camera: a pure renderer of robot top markers and the ball.

`render_frame(poses, ids, ball_xy, model, rng, params)` -> BGR uint8 (H, W, 3).
Geometry comes from a `CameraModel` (the same JSON format vision loads, see
soccer/vision/geometry.py); markers from soccer/vision/marker.py (any MarkerSpec).
Effects: pose noise (drawn pose = true pose + N(0, sigma)), a lighting gradient with
vignetting, an overall light gain, Gaussian blur of the robot and ball regions,
additive pixel noise.

Fast by construction: the lit, blurred background and a bank of pixel noise are
made once per (model, params); a frame is a copy of the background, a few dozen
anti-aliased `cv2.fillPoly` calls (circles as polygons projected through the camera
model at their own height -- plates at the homography plane, the ball at its centre,
lines on the carpet -- so any tilt, homography or distortion is honoured), per-robot
ROI blurs and two saturating adds of a randomly shifted window of the noise bank. No clocks, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.kernel.field import FIELD
from soccer.vision import marker
from soccer.vision.geometry import CameraModel

__all__ = ["CameraModel", "RenderParams", "Renderer", "render_frame", "visible"]

_SHIFT = 4  # fixed-point bits for sub-pixel drawing
_CIRCLE_VERTS = 24
_NOISE_PAD = 64


@dataclass(frozen=True)
class RenderParams:
    pixel_noise_std: float = 3.0
    """Additive Gaussian pixel noise, grey levels (per channel)."""
    blur_sigma_px: float = 0.8
    """Gaussian blur of robots and ball (focus / motion), pixels; 0 = off."""
    lighting_gradient: float = 0.25
    """Brightness falls by up to this fraction across the image (plus vignetting)."""
    light_gain: float = 1.0
    """Overall brightness factor (0.45 = a dim hall), on top of the gradient."""
    pose_noise_m: float = 0.0
    """Std of the position noise added to each drawn pose, metres."""
    pose_noise_rad: float = 0.0
    """Std of the heading noise added to each drawn pose, radians."""
    field_lines: bool = True
    marker: str = "color"
    """"color" (soccer/vision/marker.py) or "aruco" (soccer/vision/aruco.py, printed markers)."""
    pattern: str = "project"
    """Colour pattern drawn: a name of soccer.vision.marker.PATTERNS ("project", "ssl2010")."""
    noise_seed: int = 0
    """Seed of the pixel-noise bank (made once per renderer)."""


def _circle(n: int = _CIRCLE_VERTS) -> NDArray[np.float64]:
    a = np.arange(n) * (2 * math.pi / n)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def _marker_shapes(
    spec: marker.MarkerSpec = marker.PROJECT,
) -> tuple[NDArray[np.float64], list[slice]]:
    """All marker polygons in the marker frame: plate, centre, spots (stacked)."""
    h = spec.plate_size_m / 2
    if spec.plate_shape == "circle":  # an SSL robot: round, flat at the front
        a = np.linspace(math.radians(45), math.radians(315), 40)
        plate = h * np.stack([np.cos(a), np.sin(a)], axis=1)
    else:
        plate = np.array([[h, h], [-h, h], [-h, -h], [h, -h]])
    circ = _circle()
    parts = [plate, spec.center_radius_m * circ]
    parts += [off + spec.spot_radius_m * circ for off in spec.spot_offsets()]
    slices, i = [], 0
    for p in parts:
        slices.append(slice(i, i + len(p)))
        i += len(p)
    return np.vstack(parts), slices


_BALL = marker.BALL_RADIUS_M * _circle(32)


class Renderer:
    """Renders frames for one camera model and one set of effects (cached state)."""

    def __init__(self, model: CameraModel, params: RenderParams | None = None) -> None:
        self.model = model
        self.params = params or RenderParams()
        self.pattern = marker.load_pattern(self.params.pattern)
        self._shapes, self._slices = _marker_shapes(self.pattern)
        w, h = model.width, model.height
        g = float(self.params.lighting_gradient)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        xn, yn = xx / max(w - 1, 1), yy / max(h - 1, 1)
        r2 = (xn - 0.5) ** 2 + (yn - 0.5) ** 2
        self.gain = (self.params.light_gain
                     * (1.0 + g * (0.35 - 0.6 * xn - 0.4 * yn - 0.4 * r2))).astype(np.float32)
        self.background = self._background()
        rng = np.random.default_rng(self.params.noise_seed)
        if self.params.pixel_noise_std > 0:
            n = rng.normal(0.0, self.params.pixel_noise_std, (h + _NOISE_PAD, w + _NOISE_PAD, 3))
            n = np.rint(n)
            self._noise_pos = np.clip(n, 0, 255).astype(np.uint8)
            self._noise_neg = np.clip(-n, 0, 255).astype(np.uint8)
        self._aruco_tiles: dict[int, NDArray[np.float32]] = {}
        self._team = {c: np.array(marker.COLORS_BGR[marker.CLASS_NAMES[c]], float)
                      for c in range(1, len(marker.CLASS_NAMES))}

    def _background(self) -> NDArray[np.uint8]:
        m = self.model
        img = np.empty((m.height, m.width, 3), np.float32)
        img[:] = np.array(marker.BACKGROUND_BGR["field"], np.float32)
        if self.params.field_lines:
            lines = np.zeros((m.height, m.width), np.uint8)
            f = FIELD
            cx = (f.x_min + f.x_max) / 2
            cy = (f.y_min + f.y_max) / 2
            border = [[f.x_min + 0.05, f.y_min + 0.05], [f.x_max - 0.05, f.y_min + 0.05],
                      [f.x_max - 0.05, f.y_max - 0.05], [f.x_min + 0.05, f.y_max - 0.05]]
            polys = [np.array(border), np.array([[cx, f.y_min + 0.05], [cx, f.y_max - 0.05]])]
            polys.append(np.array([cx, cy]) + 0.4 * _circle(64))
            thick = max(1, round(0.01 * m.pixels_per_metre()))
            for p in polys:
                pts = np.round(m.field_to_pixel(p, 0.0) * (1 << _SHIFT)).astype(np.int32)
                closed = len(p) > 2
                cv2.polylines(lines, [pts], closed, 255, thick, cv2.LINE_AA, _SHIFT)
            a = (lines.astype(np.float32) / 255.0)[..., None]
            img = img * (1 - a) + a * np.array(marker.BACKGROUND_BGR["line"], np.float32)
        img *= self.gain[..., None]
        out = np.clip(img, 0, 255).astype(np.uint8)
        if self.params.blur_sigma_px > 0:
            out = np.asarray(cv2.GaussianBlur(out, (0, 0), self.params.blur_sigma_px), np.uint8)
        return out

    def drawn_poses(self, poses: ArrayLike, rng: np.random.Generator) -> NDArray[np.float64]:
        """The poses actually drawn: true poses plus the configured pose noise."""
        p = np.array(poses, dtype=float).reshape(-1, 3)
        if self.params.pose_noise_m > 0:
            p[:, :2] += rng.normal(0.0, self.params.pose_noise_m, (len(p), 2))
        if self.params.pose_noise_rad > 0:
            p[:, 2] += rng.normal(0.0, self.params.pose_noise_rad, len(p))
        return p

    def render(
        self,
        poses: ArrayLike,
        ids: ArrayLike,
        ball_xy: ArrayLike | None,
        rng: np.random.Generator,
        out: NDArray[np.uint8] | None = None,
    ) -> NDArray[np.uint8]:
        """One frame. `poses` (N, 3) field metres/radians, `ids` (N,) 0..31."""
        ids_arr = np.asarray(ids, dtype=int).reshape(-1)
        p = self.drawn_poses(poses, rng)
        if len(p) != len(ids_arr):
            raise ValueError(f"{len(p)} poses but {len(ids_arr)} ids")
        m = self.model
        img = out if out is not None else np.empty_like(self.background)
        np.copyto(img, self.background)
        h, w = m.height, m.width
        rois: list[tuple[int, int, int, int]] = []
        shapes = []
        if len(p):
            c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
            rot = np.stack([np.stack([c, -s], 1), np.stack([s, c], 1)], 1)  # (N, 2, 2)
            world = np.einsum("nij,kj->nki", rot, self._shapes) + p[:, None, :2]
            px = m.field_to_pixel(world.reshape(-1, 2)).reshape(len(p), -1, 2)
            shapes = list(px)
        centre_px = m.field_to_pixel(p[:, :2]) if len(p) else np.zeros((0, 2))
        for i, rid in enumerate(ids_arr):
            if self.params.marker == "aruco":
                rois.append(self._draw_aruco(img, p[i], int(rid)))
                continue
            team, spots = self.pattern.encode_id(int(rid))
            pts = shapes[i]
            cu, cv = centre_px[i]
            gain = float(self.gain[min(max(int(cv), 0), h - 1), min(max(int(cu), 0), w - 1)])
            fixed = np.round(pts * (1 << _SHIFT)).astype(np.int32)
            cols = [np.array(marker.BACKGROUND_BGR["plate"], float), self._team[team]]
            cols += [self._team[sc] for sc in spots]
            for sl, col in zip(self._slices, cols, strict=True):
                colour = tuple(float(v) for v in np.clip(col * gain, 0, 255))
                cv2.fillPoly(img, [fixed[sl]], colour, cv2.LINE_AA, _SHIFT)
            rois.append(_bbox(pts, w, h))
        if ball_xy is not None:
            b = np.asarray(ball_xy, dtype=float).reshape(2)
            # the ball's outline is drawn at its centre's height (a sphere seen from ~3 m)
            bpx = m.field_to_pixel(_BALL + b, marker.BALL_RADIUS_M)
            bc = m.field_to_pixel(b[None], marker.BALL_RADIUS_M)[0]
            gain = float(self.gain[min(max(int(bc[1]), 0), h - 1), min(max(int(bc[0]), 0), w - 1)])
            colour = tuple(float(v) for v in np.clip(self._team[marker.ORANGE] * gain, 0, 255))
            cv2.fillPoly(img, [np.round(bpx * (1 << _SHIFT)).astype(np.int32)], colour,
                         cv2.LINE_AA, _SHIFT)
            rois.append(_bbox(bpx, w, h))
        sigma = self.params.blur_sigma_px
        if sigma > 0:
            pad = int(math.ceil(3 * sigma)) + 1
            for x0, y0, x1, y1 in rois:
                x0, y0 = max(x0 - pad, 0), max(y0 - pad, 0)
                x1, y1 = min(x1 + pad, w), min(y1 + pad, h)
                if x1 > x0 and y1 > y0:
                    roi = img[y0:y1, x0:x1]
                    cv2.GaussianBlur(roi, (0, 0), sigma, dst=roi)
        if self.params.pixel_noise_std > 0:
            oy, ox = (int(v) for v in rng.integers(0, _NOISE_PAD, 2))
            cv2.add(img, self._noise_pos[oy:oy + h, ox:ox + w], dst=img)
            cv2.subtract(img, self._noise_neg[oy:oy + h, ox:ox + w], dst=img)
        return img


    def _draw_aruco(
        self, img: NDArray[np.uint8], pose: NDArray[np.float64], rid: int
    ) -> tuple[int, int, int, int]:
        from soccer.vision import aruco

        if not 0 <= rid <= marker.MAX_ID:
            raise ValueError(f"marker id must be 0..{marker.MAX_ID}, got {rid}")
        m = self.model
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, -s], [s, c]])
        h = marker.PLATE_SIZE_M / 2
        a = aruco.ARUCO_SIZE_M / 2
        plate = m.field_to_pixel(np.array([[h, h], [h, -h], [-h, -h], [-h, h]]) @ rot.T + pose[:2])
        quad = m.field_to_pixel(np.array([[a, a], [a, -a], [-a, -a], [-a, a]]) @ rot.T + pose[:2])
        cu, cv = plate.mean(axis=0)
        gain = float(self.gain[min(max(int(cv), 0), m.height - 1),
                               min(max(int(cu), 0), m.width - 1)])
        white = tuple(float(min(255.0, 235.0 * gain)) for _ in range(3))
        cv2.fillPoly(img, [np.round(plate * (1 << _SHIFT)).astype(np.int32)], white,
                     cv2.LINE_AA, _SHIFT)
        x0, y0, x1, y1 = _bbox(plate, m.width, m.height)
        if x1 <= x0 or y1 <= y0:
            return x0, y0, x1, y1
        tile = self._aruco_tiles.get(rid)
        if tile is None:
            g = aruco.marker_image(rid, 96).astype(np.float32) * (235.0 / 255.0) + 10.0
            tile = np.asarray(cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), np.float32)
            self._aruco_tiles[rid] = tile
        n = tile.shape[0]
        src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]],
                       np.float32)
        hom = cv2.getPerspectiveTransform(src, (quad - (x0, y0)).astype(np.float32))
        roi = img[y0:y1, x0:x1]
        warped = cv2.warpPerspective(tile * gain, hom, (x1 - x0, y1 - y0), flags=cv2.INTER_AREA,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=(-1, -1, -1))
        inside = warped[..., 0] >= 0
        roi[inside] = np.clip(warped[inside], 0, 255).astype(np.uint8)
        return x0, y0, x1, y1


def _bbox(pts: NDArray[np.float64], w: int, h: int) -> tuple[int, int, int, int]:
    x0, y0 = np.floor(pts.min(axis=0)).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int) + 1
    return int(max(x0, 0)), int(max(y0, 0)), int(min(x1, w)), int(min(y1, h))


_CACHE: dict[tuple[int, RenderParams], Renderer] = {}


def render_frame(
    poses: ArrayLike,
    ids: ArrayLike,
    ball_xy: ArrayLike | None,
    model: CameraModel,
    rng: np.random.Generator,
    params: RenderParams | None = None,
) -> NDArray[np.uint8]:
    """Render one BGR frame (a Renderer is cached per model object and params)."""
    prm = params or RenderParams()
    key = (id(model), prm)
    r = _CACHE.get(key)
    if r is None or r.model is not model:
        if len(_CACHE) > 8:
            _CACHE.clear()
        r = _CACHE[key] = Renderer(model, prm)
    return r.render(poses, ids, ball_xy, rng)


def visible(
    poses: ArrayLike, model: CameraModel, margin_px: float = 1.0,
    spec: marker.MarkerSpec = marker.PROJECT,
) -> NDArray[np.bool_]:
    """(N,) True where a robot's whole top plate lies inside the image."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if not len(p):
        return np.zeros(0, bool)
    h = spec.plate_size_m / 2 * (math.sqrt(2) if spec.plate_shape == "square" else 1.0)
    ring = h * _circle(8)
    pts = (p[:, None, :2] + ring[None]).reshape(-1, 2)
    uv = model.field_to_pixel(pts).reshape(len(p), -1, 2)
    ok = (uv[..., 0] >= margin_px) & (uv[..., 0] <= model.width - 1 - margin_px)
    ok &= (uv[..., 1] >= margin_px) & (uv[..., 1] <= model.height - 1 - margin_px)
    return np.asarray(ok.all(axis=1))
