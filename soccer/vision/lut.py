"""Colour lookup table: one table lookup per pixel (the CMVision / SSL-Vision approach).

A BGR pixel is quantised to `bits` bits per channel; the (2**bits)**3 table holds its
colour class (soccer.vision.marker class indices, 0 = none). The table is built from
calibration samples: each class is modelled as a Gaussian in BGR (mean, covariance
from its samples, regularised), every table cell gets the class with the smallest
Mahalanobis distance, or NONE if that distance is too large or the winner is a
"background" class (carpet, top plate, lines). For the virtual camera the samples
are derived from the marker colours under the renderer's lighting range.

`GainAdaptiveLut` is the marker-derived table that follows the light: it estimates the
frame's brightness from the carpet (a sparse median) and uses the table built for that
gain (cached per 10 % step), so a dim hall (gain 0.45) classifies like a bright one.

Pure: numpy in, numpy out. File format: `.npz` with `table`, `bits`, `names`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soccer.vision import marker


class LutError(ValueError):
    """A colour table that cannot be used; the text says why."""


@dataclass(frozen=True, eq=False)
class ColorLut:
    table: NDArray[np.uint8]
    bits: int = 6
    names: tuple[str, ...] = marker.CLASS_NAMES

    def __post_init__(self) -> None:
        if not 3 <= self.bits <= 8:
            raise LutError(f"bits must be 3..8, got {self.bits}")
        if self.table.shape != (1 << (3 * self.bits),) or self.table.dtype != np.uint8:
            raise LutError(f"table must be uint8 of length 2**{3 * self.bits}")
        if int(self.table.max(initial=0)) >= len(self.names):
            raise LutError("table refers to a class with no name")

    def indices(self, img: NDArray[np.uint8]) -> NDArray[np.intp]:
        """(H, W, 3) BGR -> (H, W) table indices."""
        s = 8 - self.bits
        q = img >> s if s else img
        b, g, r = q[..., 0], q[..., 1], q[..., 2]
        return np.asarray(
            (b.astype(np.intp) << (2 * self.bits)) | (g.astype(np.intp) << self.bits) | r
        )

    def classify(self, img: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """(H, W, 3) BGR uint8 -> (H, W) class image (uint8), one lookup per pixel."""
        return self.table[self.indices(img)]

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            Path(path), table=self.table, bits=np.int64(self.bits), names=np.array(self.names)
        )

    @staticmethod
    def load(path: str | Path) -> ColorLut:
        try:
            with np.load(Path(path), allow_pickle=False) as z:
                table = np.asarray(z["table"])
                bits = int(z["bits"])
                names = tuple(str(n) for n in z["names"])
        except Exception as exc:  # noqa: BLE001 - zip, pickle, key, value errors alike
            raise LutError(f"cannot read colour table {path}: {exc}") from None
        if names[: len(marker.CLASS_NAMES)] != marker.CLASS_NAMES:
            raise LutError(f"colour table {path}: classes {names} do not match the marker")
        try:
            return ColorLut(table.astype(np.uint8) if table.dtype == np.uint8 else table, bits,
                            names)
        except LutError as exc:
            raise LutError(f"colour table {path}: {exc}") from None


def build_lut(
    samples: dict[int, NDArray[Any]],
    background: list[NDArray[Any]] | None = None,
    bits: int = 6,
    max_sigma: float = 4.0,
    reg_std: float = 4.0,
) -> ColorLut:
    """Table from labelled BGR samples: {class index: (N, 3)}, plus background samples.

    `max_sigma`: a cell farther than this many standard deviations from every class
    stays NONE. `reg_std`: grey levels of isotropic spread added to each covariance.
    """
    models: list[tuple[int, NDArray[Any], NDArray[Any]]] = []
    groups = [(int(c), np.asarray(s, float).reshape(-1, 3)) for c, s in samples.items()]
    groups += [(marker.NONE, np.asarray(s, float).reshape(-1, 3)) for s in background or []]
    for cls, pts in groups:
        if not 0 <= cls < len(marker.CLASS_NAMES):
            raise LutError(f"unknown class index {cls}")
        if len(pts) < 4:
            raise LutError(f"class {marker.CLASS_NAMES[cls]}: need >= 4 samples, got {len(pts)}")
        mean = pts.mean(axis=0)
        cov = np.cov(pts.T) + np.eye(3) * reg_std**2
        models.append((cls, mean, np.linalg.inv(cov)))
    n = 1 << bits
    step = 256 / n
    centres = (np.arange(n) + 0.5) * step
    b, g, r = np.meshgrid(centres, centres, centres, indexing="ij")
    cells = np.stack([b.ravel(), g.ravel(), r.ravel()], axis=1)
    best = np.full(len(cells), np.inf)
    label = np.zeros(len(cells), np.uint8)
    for cls, mean, icov in models:
        d = cells - mean
        d2 = np.einsum("ni,ij,nj->n", d, icov, d)
        better = d2 < best
        best[better] = d2[better]
        label[better] = cls
    label[best > max_sigma**2] = marker.NONE
    return ColorLut(label, bits)


def marker_samples(
    gain_range: tuple[float, float] = (0.65, 1.15), noise_std: float = 4.0, n: int = 400,
    seed: int = 0,
) -> tuple[dict[int, NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Synthetic samples of every marker colour under a range of lighting gains."""
    rng = np.random.default_rng(seed)

    def spread(bgr: tuple[int, int, int]) -> NDArray[np.float64]:
        gain = rng.uniform(*gain_range, n)[:, None]
        pts = np.asarray(bgr, float)[None] * gain + rng.normal(0, noise_std, (n, 3))
        return np.clip(pts, 0, 255)

    cls = {i: spread(marker.COLORS_BGR[name]) for i, name in enumerate(marker.CLASS_NAMES) if i}
    bg = [spread(c) for c in marker.BACKGROUND_BGR.values()]
    return cls, bg


def marker_lut(bits: int = 6, gain_range: tuple[float, float] = (0.65, 1.15)) -> ColorLut:
    """The table for the virtual camera, derived from the marker definition."""
    cls, bg = marker_samples(gain_range)
    return build_lut(cls, bg, bits=bits)


class GainAdaptiveLut:
    """Marker-derived tables for the frame's light level (an exposure compensation).

    The light level g is the median green of the carpet over a sparse grid divided by
    the nominal carpet green; the table covers `gain_range * g / reference_gain`.
    Within `step` of `reference_gain` the default table is used unchanged.
    """

    def __init__(
        self, bits: int = 6, gain_range: tuple[float, float] = (0.65, 1.15),
        reference_gain: float = 0.95, step: float = 0.10, grid_px: int = 32,
    ) -> None:
        self.bits, self.gain_range = bits, gain_range
        self.reference_gain, self.step, self.grid_px = reference_gain, step, grid_px
        self._tables: dict[int, ColorLut] = {0: marker_lut(bits, gain_range)}
        self.base = self._tables[0]

    def light_level(self, img: NDArray[np.uint8]) -> float:
        """Median carpet brightness of the frame relative to the nominal carpet."""
        g = img[:: self.grid_px, :: self.grid_px, 1]
        nominal = marker.BACKGROUND_BGR["field"][1]
        return max(float(np.median(g)), 1.0) / nominal

    def for_gain(self, gain: float) -> ColorLut:
        k = int(round(math.log(max(gain, 1e-3) / self.reference_gain) / math.log1p(self.step)))
        k = max(-12, min(6, k))
        t = self._tables.get(k)
        if t is None:
            f = (1 + self.step) ** k
            lo, hi = self.gain_range
            t = self._tables[k] = marker_lut(self.bits, (lo * f, hi * f))
        return t

    def for_frame(self, img: NDArray[np.uint8]) -> ColorLut:
        return self.for_gain(self.light_level(img))


# ---- colour calibration from a user's clicks (issue 16.1) ------------------------------

CLICK_CLASSES: dict[str, int] = {
    "ball": marker.ORANGE, "orange": marker.ORANGE, "yellow": marker.YELLOW,
    "blue": marker.BLUE, "green": marker.GREEN, "pink": marker.PINK,
    "field": marker.NONE, "line": marker.NONE, "other": marker.NONE,
}
"""Sample classes a user clicks; field, line and other are modelled as classes of their
own (so a line pixel is not "the closest colour") and all classify as NONE."""


def samples_from_clicks(
    img: NDArray[np.uint8], clicks: list[tuple[float, float, str]], radius_px: int = 3,
) -> dict[str, NDArray[np.float64]]:
    """BGR pixels in a disc of `radius_px` around each click (u, v, class) -> {class: (N, 3)}.

    LutError names the first click outside the image or with an unknown class."""
    if img.ndim != 3 or img.shape[2] != 3:
        raise LutError("clicks need a BGR colour image")
    h, w = img.shape[:2]
    r = int(radius_px)
    if not 0 <= r <= 50:
        raise LutError(f"click radius must be 0..50 px, got {radius_px}")
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = dx**2 + dy**2 <= r * r
    out: dict[str, list[NDArray[np.float64]]] = {}
    for n, (u, v, name) in enumerate(clicks, 1):
        cls = str(name).strip().lower()
        if cls not in CLICK_CLASSES:
            raise LutError(f"click {n}: class {name!r} is not one of {', '.join(CLICK_CLASSES)}")
        if not (math.isfinite(u) and math.isfinite(v) and 0 <= u <= w - 1 and 0 <= v <= h - 1):
            raise LutError(f"click {n}: pixel ({u}, {v}) is outside the {w}x{h} image")
        cu, cv = int(round(u)), int(round(v))
        ys, xs = cv + dy[disc], cu + dx[disc]
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        out.setdefault("ball" if cls == "orange" else cls, []).append(
            img[ys[ok], xs[ok]].astype(float))
    return {k: np.vstack(v) for k, v in out.items()}


def build_lut_clusters(
    samples: dict[str, NDArray[Any]], bits: int = 6, max_clusters: int = 3,
    quantile: float = 0.995, margin: float = 1.5, reg_std: float = 4.0, seed: int = 0,
) -> ColorLut:
    """Table from named samples ({class name of CLICK_CLASSES: (N, 3) BGR}).

    Each class is split into up to `max_clusters` clusters (k-means; one per ~30
    samples), each a Gaussian (covariance + `reg_std` grey levels). A cluster's reach
    is learned from its own samples: the `quantile` of their Mahalanobis distances times
    `margin`. A cell takes the cluster nearest in units of that reach; beyond every
    reach, or nearest to a field / line / other cluster, it is NONE.
    """
    import cv2

    models: list[tuple[int, NDArray[Any], NDArray[Any], float]] = []
    rng = np.random.default_rng(seed)
    for name, pts_any in samples.items():
        if name not in CLICK_CLASSES:
            raise LutError(f"unknown sample class {name!r}")
        pts = np.asarray(pts_any, float).reshape(-1, 3)
        if len(pts) < 4:
            raise LutError(f"class {name}: need >= 4 samples, got {len(pts)}")
        k = int(max(1, min(max_clusters, len(pts) // 30)))
        labels: NDArray[np.int64] = np.zeros(len(pts), np.int64)
        if k > 1:
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.5)
            _c, lab, _ = cv2.kmeans(pts.astype(np.float32), k, None, crit, 3,
                                    cv2.KMEANS_PP_CENTERS)
            labels = np.asarray(lab, np.int64).ravel()
        for j in range(k):
            p = pts[labels == j]
            if len(p) < 4:
                continue
            mean = p.mean(axis=0)
            icov = np.linalg.inv(np.cov(p.T) + np.eye(3) * reg_std**2)
            d = np.sqrt(np.einsum("ni,ij,nj->n", p - mean, icov, p - mean))
            reach = max(float(np.quantile(d, quantile)) * margin, 3.0)
            models.append((CLICK_CLASSES[name], mean, icov, reach))
    if not any(c != marker.NONE for c, *_ in models):
        raise LutError("no samples of any marker colour (ball, yellow, blue, green, pink)")
    n = 1 << bits
    centres = (np.arange(n) + 0.5) * (256 / n)
    b, g, r = np.meshgrid(centres, centres, centres, indexing="ij")
    cells = np.stack([b.ravel(), g.ravel(), r.ravel()], axis=1)
    best = np.full(len(cells), np.inf)
    label = np.zeros(len(cells), np.uint8)
    for cls, mean, icov, reach in models:
        d = cells - mean
        score = np.sqrt(np.einsum("ni,ij,nj->n", d, icov, d)) / reach
        better = score < best
        best[better] = score[better]
        label[better] = cls
    label[best > 1.0] = marker.NONE
    return ColorLut(label, bits)
