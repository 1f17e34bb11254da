"""`bench vision`: detection speed (LUT vs naive HSV) and accuracy on rendered frames.

Scenes are seeded: 22 robots at random non-overlapping poses with random distinct ids
(0..31), the ball clear of them, rendered by soccer.simbot.camera with pixel noise, blur and
the lighting gradient. Accuracy compares detections with the poses the renderer drew.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.kernel.field import FIELD, Field
from soccer.kernel.kinematics import wrap_angle
from soccer.simbot.camera import Renderer, RenderParams, visible
from soccer.tools.bench.naive_vision import NaiveDetector
from soccer.vision.detect import ColorDetector, Detections, DetectorParams
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import GainAdaptiveLut


@dataclass
class Scene:
    poses: NDArray[np.float64]
    ids: NDArray[np.int64]
    ball: NDArray[np.float64]


def make_scene(
    rng: np.random.Generator, n: int = 22, fld: Field = FIELD, edge_robots: int = 2,
    spacing_m: float = 0.09, n_ids: int = 32,
) -> Scene:
    """n robots >= `spacing_m` apart with distinct ids of 0..n_ids-1; `edge_robots` of
    them straddle the edge."""
    lo = np.array([fld.x_min, fld.y_min])
    hi = np.array([fld.x_max, fld.y_max])
    pts: list[NDArray[np.float64]] = []
    while len(pts) < n:
        if len(pts) < edge_robots:  # partly outside the view: must not give a wrong id
            p = rng.uniform(lo, hi)
            axis = int(rng.integers(0, 2))
            p[axis] = (lo if rng.random() < 0.5 else hi)[axis] + rng.uniform(-0.03, 0.03)
        else:
            p = rng.uniform(lo + spacing_m / 2, hi - spacing_m / 2)
        if all(np.hypot(*(p - q)) > spacing_m for q in pts):
            pts.append(p)
    poses = np.column_stack([np.array(pts), rng.uniform(-np.pi, np.pi, n)])
    ids = rng.permutation(n_ids)[:n].astype(np.int64)
    while True:
        ball = rng.uniform(lo + 0.03, hi - 0.03)
        if min(np.hypot(*(ball - q)) for q in pts) > spacing_m / 2 + 0.02:
            return Scene(poses, ids, ball)


@dataclass
class Score:
    visible: int = 0
    detected_visible: int = 0
    missed: int = 0
    wrong_id: int = 0
    frames: int = 0
    pos_err_m: list[float] | None = None
    head_err_rad: list[float] | None = None
    ball_err_m: list[float] | None = None
    ball_missed: int = 0

    def __post_init__(self) -> None:
        self.pos_err_m, self.head_err_rad, self.ball_err_m = [], [], []

    def add(self, det: Detections, truth: Scene, vis: NDArray[np.bool_]) -> None:
        assert self.pos_err_m is not None and self.head_err_rad is not None
        assert self.ball_err_m is not None
        self.frames += 1
        self.visible += int(vis.sum())
        for rid, pose, _c in zip(det.ids, det.poses, det.confidence, strict=True):
            k = np.flatnonzero(truth.ids == rid)
            if not len(k) or np.hypot(*(pose[:2] - truth.poses[k[0], :2])) > 0.02:
                self.wrong_id += 1
                continue
            self.pos_err_m.append(float(np.hypot(*(pose[:2] - truth.poses[k[0], :2]))))
            self.head_err_rad.append(float(abs(wrap_angle(pose[2] - truth.poses[k[0], 2]))))
        for i, rid in enumerate(truth.ids):
            if vis[i]:
                if rid in det.ids:
                    self.detected_visible += 1
                else:
                    self.missed += 1
        if det.ball is None:
            self.ball_missed += 1
        else:
            self.ball_err_m.append(float(np.hypot(*(det.ball - truth.ball))))

    def summary(self) -> dict[str, float | int]:
        p = np.array(self.pos_err_m or [np.nan])
        h = np.degrees(np.array(self.head_err_rad or [np.nan]))
        b = np.array(self.ball_err_m or [np.nan])
        return {
            "frames": self.frames,
            "visible_robots": self.visible,
            "missed_visible": self.missed,
            "wrong_id": self.wrong_id,
            "pos_err_p50_mm": float(np.percentile(p, 50) * 1e3),
            "pos_err_p95_mm": float(np.percentile(p, 95) * 1e3),
            "pos_err_max_mm": float(p.max() * 1e3),
            "heading_err_p50_deg": float(np.percentile(h, 50)),
            "heading_err_p95_deg": float(np.percentile(h, 95)),
            "heading_err_max_deg": float(h.max()),
            "ball_missed": self.ball_missed,
            "ball_err_p95_mm": float(np.percentile(b, 95) * 1e3),
        }


def accuracy(
    frames: int = 1000, width: int = 1280, height: int = 1024, seed: int = 1,
    params: RenderParams | None = None, fld: Field = FIELD, model: CameraModel | None = None,
    detector: DetectorParams | None = None,
) -> dict[str, float | int]:
    """Detections vs the true poses over `frames` seeded scenes (drawn = true + pose noise).

    `model`: the camera (default: the ideal virtual one; `CameraModel.mounted()` is a
    tilted, distorted camera 3 m up). `detector`: the detector's parameters."""
    return score_variants(frames, width, height, seed, params, fld, model,
                          {"": detector or DetectorParams()})[""]


def score_variants(
    frames: int, width: int, height: int, seed: int, params: RenderParams | None,
    fld: Field, model: CameraModel | None, variants: dict[str, DetectorParams],
) -> dict[str, dict[str, float | int]]:
    """`accuracy` for several detector parameter sets on the very same frames; each
    summary also has `detected_pct` and the detector's `cpu_ms_median` (thread CPU)."""
    prm = params or RenderParams()
    model = model or CameraModel.virtual(width, height, fld)
    noisy = Renderer(model, prm)  # only for its pose-noise model
    rend = Renderer(model, replace(prm, pose_noise_m=0.0, pose_noise_rad=0.0))
    spec = rend.pattern
    lut = GainAdaptiveLut()
    dets = {k: ColorDetector(model, lut, v, pattern=spec, fld=fld) for k, v in variants.items()}
    scores = {k: Score() for k in dets}
    cpu: dict[str, list[float]] = {k: [] for k in dets}
    rng = np.random.default_rng(seed)
    spacing = 0.09 if spec.plate_shape == "square" else spec.plate_size_m + 0.01
    for _ in range(frames):
        sc = make_scene(rng, fld=fld, spacing_m=spacing, n_ids=spec.max_id + 1)
        drawn = noisy.drawn_poses(sc.poses, rng)
        img = rend.render(drawn, sc.ids, sc.ball, rng)
        # score against the true pose (what soccer/sim/truth says), which with pose noise
        # differs from the drawn one; visibility is judged on what was drawn
        vis = visible(drawn, model, spec=spec)
        for k, d in dets.items():
            c0 = time.thread_time()
            det = d.detect(img)
            cpu[k].append(time.thread_time() - c0)
            scores[k].add(det, sc, vis)
    out = {}
    for k, sc_ in scores.items():
        s = sc_.summary()
        s["detected_pct"] = 100.0 * (1 - s["missed_visible"] / max(1, s["visible_robots"]))
        s["cpu_ms_median"] = 1e3 * float(np.median(cpu[k])) if cpu[k] else float("nan")
        out[k] = s
    return out


def second_pass(frames: int = 400, scenario: str = "dim_blur_tilted",
                seed: int | None = None) -> dict[str, dict[str, float | int]]:
    """One scenario of SCENARIOS (or "ideal", "pose_noise"), detector without and with the
    second pass, same frames; the seed is the one `run` uses for that scenario by default."""
    kw: dict[str, object] = dict(EXTRA_SCENARIOS.get(scenario) or SCENARIOS[scenario])
    default_seed = {"ideal": 1, "pose_noise": 2}.get(scenario, 3)
    s = seed if seed is not None else default_seed
    return score_variants(
        frames, 1280, 1024, s, kw.get("params"), FIELD, kw.get("model"),  # type: ignore[arg-type]
        {"without": DetectorParams(second_pass=False), "with": DetectorParams()})


def timing(
    width: int, height: int, frames: int = 100, seed: int = 2, fld: Field = FIELD,
) -> dict[str, float]:
    """Single-threaded ms/frame of the LUT detector and the naive pipeline, same frames."""
    cv2.setNumThreads(1)
    model = CameraModel.virtual(width, height, fld)
    rend = Renderer(model, RenderParams())
    det = ColorDetector(model, GainAdaptiveLut(), fld=fld)
    naive = NaiveDetector(det)
    rng = np.random.default_rng(seed)
    imgs = []
    for _ in range(min(frames, 50)):
        sc = make_scene(rng, fld=fld, edge_robots=0)
        imgs.append(rend.render(sc.poses, sc.ids, sc.ball, rng))
    out: dict[str, float] = {"width": width, "height": height, "frames": frames,
                             "px_per_m": model.pixels_per_metre()}
    for name, d in (("lut", det), ("naive", naive)):
        d.detect(imgs[0])  # warm up
        ts, cpu, found = [], [], 0
        for i in range(frames):
            img = imgs[i % len(imgs)]
            t0, c0 = time.perf_counter(), time.thread_time()
            r = d.detect(img)
            ts.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
            found += len(r.ids)
        a = np.array(ts) * 1e3
        out[f"{name}_ms_median"] = float(np.median(a))
        out[f"{name}_ms_p95"] = float(np.percentile(a, 95))
        out[f"{name}_cpu_ms_median"] = float(np.median(np.array(cpu) * 1e3))
        out[f"{name}_robots_per_frame"] = found / frames
    out["speedup"] = out["naive_ms_median"] / out["lut_ms_median"]
    out["speedup_cpu"] = out["naive_cpu_ms_median"] / out["lut_cpu_ms_median"]
    return out


SCENARIOS: dict[str, dict[str, Any]] = {
    "tilted": {"model": CameraModel.mounted(1280, 1024)},
    "dim": {"params": RenderParams(light_gain=0.45)},
    "blur": {"params": RenderParams(blur_sigma_px=1.5)},
    "dim_blur_tilted": {"params": RenderParams(light_gain=0.45, blur_sigma_px=1.5),
                        "model": CameraModel.mounted(1280, 1024)},
    "ssl2010": {"params": RenderParams(pattern="ssl2010")},
}
"""Harder cameras (issue 14): 3 m up, tilted 4 deg, rolled 1.5 deg, barrel lens; a dim
hall (gain 0.45); a soft focus (blur sigma 1.5 px)."""


EXTRA_SCENARIOS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "pose_noise": {"params": RenderParams(pose_noise_m=0.002, pose_noise_rad=0.01)},
}
"""The first two accuracy rows of `run` (the ideal camera; simbot's pose noise)."""


def run(frames: int = 200, accuracy_frames: int = 1000, seed: int = 1) -> dict[str, object]:
    """Everything `bench vision` prints."""
    view_640 = Field(0.0, 2.0, 0.0, 1.5)  # a 640x480 camera over 2.0 x 1.5 m: 320 px/m
    res: dict[str, object] = {
        "timing": [timing(1280, 1024, frames), timing(640, 480, frames, fld=view_640)],
        "render_params": asdict(RenderParams()),
    }
    if accuracy_frames:
        res["accuracy_1280x1024"] = accuracy(accuracy_frames, seed=seed)
        res["accuracy_1280x1024_pose_noise"] = accuracy(
            accuracy_frames, seed=seed + 1,
            params=RenderParams(pose_noise_m=0.002, pose_noise_rad=0.01),
        )
        for key, kw in SCENARIOS.items():
            res[f"accuracy_1280x1024_{key}"] = accuracy(accuracy_frames, seed=seed + 2, **kw)
    return res
