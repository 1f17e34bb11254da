"""Calibration: real circle-grid photos, synthetic chessboards, field homography, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from soccer.vision.calib import Pattern, calibrate_field, calibrate_intrinsics
from soccer.vision.geometry import CalibrationError, CameraModel
from tests.conftest import REPO, SHARED

ACIRCLES = SHARED / "data" / "calibration" / "acircles-4x11"


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "soccer.tools.cli", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


@pytest.mark.skipif(not ACIRCLES.is_dir(),
                    reason=f"real calibration photos not found at {ACIRCLES} (../shared)")
def test_real_acircles_photos_calibrate_below_0_1_px(tmp_path: Path) -> None:
    photos = sorted(ACIRCLES.glob("*.jpg"))
    assert len(photos) == 25
    out = tmp_path / "intrinsics.json"
    r = _cli("vision", "calibrate-intrinsics", "--pattern", "acircles:4x11", *map(str, photos),
             "--out", str(out))
    assert r.returncode == 0, r.stderr
    cal = json.loads(out.read_text())
    print(r.stdout)
    assert cal["rms"] < 0.1
    assert cal["image_size"] == [640, 512]
    k = np.array(cal["camera_matrix"])
    assert k.shape == (3, 3) and 0 < k[0, 2] < 640 and 0 < k[1, 2] < 512
    assert len(cal["dist_coeffs"]) == 5
    assert "25/25" in r.stdout
    # the intrinsics file is accepted by calibrate-field (then by the service)
    m = CameraModel.load(out, require_field=False)
    assert m.rms == pytest.approx(cal["rms"])


def _chessboard_views(k: np.ndarray, dist: np.ndarray, n: int = 8) -> list[np.ndarray]:
    """Photos of a 10x7-square board (9x6 inner corners) rendered through a real lens model."""
    sq = 40
    board = np.full((7 * sq + 2 * sq, 10 * sq + 2 * sq), 255, np.uint8)
    for i in range(7):
        for j in range(10):
            if (i + j) % 2 == 0:
                board[sq + i * sq: sq + (i + 1) * sq, sq + j * sq: sq + (j + 1) * sq] = 0
    rng = np.random.default_rng(0)
    views = []
    h, w = 480, 640
    grid = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 1, 2)
    ideal_pos = cv2.undistortPoints(grid.astype(np.float64), k, dist, P=k).reshape(h, w, 2)
    map1, map2 = ideal_pos[..., 0].astype(np.float32), ideal_pos[..., 1].astype(np.float32)
    for _ in range(n):
        rvec = rng.uniform(-0.35, 0.35, 3)
        tvec = np.array([rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(550, 700)])
        rot, _ = cv2.Rodrigues(rvec)
        # plane z=0 in board pixels (centred) -> ideal image: H = K [r1 r2 t]
        c = np.array([[1, 0, -board.shape[1] / 2], [0, 1, -board.shape[0] / 2], [0, 0, 1]])
        hom = k @ np.column_stack([rot[:, 0], rot[:, 1], tvec]) @ c
        ideal = cv2.warpPerspective(board, hom, (w, h), borderValue=128)
        # distort: each distorted pixel samples the ideal image at its undistorted position
        views.append(cv2.remap(ideal, map1, map2, cv2.INTER_LINEAR))
    return views


def test_synthetic_chessboard_recovers_the_lens() -> None:
    k = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    dist = np.array([-0.15, 0.05, 0.0, 0.0, 0.0])
    res = calibrate_intrinsics(_chessboard_views(k, dist), Pattern.parse("chessboard:9x6"))
    assert res.model.rms is not None and res.model.rms < 0.3
    assert len(res.used) >= 6
    assert res.model.camera_matrix[0, 0] == pytest.approx(600, rel=0.03)
    assert res.model.dist_coeffs[0] == pytest.approx(-0.15, abs=0.05)


def test_pattern_errors() -> None:
    with pytest.raises(CalibrationError, match="bad pattern"):
        Pattern.parse("hexagons:3x3")
    blank = [np.full((100, 100), 255, np.uint8)] * 6
    with pytest.raises(CalibrationError, match="found in 0 of 6"):
        calibrate_intrinsics(blank, Pattern.parse("acircles:4x11"))


def test_field_homography_from_known_points(tmp_path: Path) -> None:
    truth = CameraModel.virtual(1280, 1024)
    field_pts = np.array([[-0.9, -0.5], [2.9, -0.5], [2.9, 2.5], [-0.9, 2.5], [1.0, 1.0]])
    px = truth.field_to_pixel(field_pts)
    model, rms = calibrate_field(CameraModel(1280, 1024), px, field_pts)
    assert rms < 1e-6
    probe = np.array([[0.3, 0.7], [2.0, 2.0]])
    assert np.allclose(model.pixel_to_field(truth.field_to_pixel(probe)), probe, atol=1e-6)
    with pytest.raises(CalibrationError, match=">= 4"):
        calibrate_field(CameraModel(1280, 1024), px[:3], field_pts[:3])
    # the same through the CLI, from a points file, then loaded as the service would
    pts_file = tmp_path / "points.json"
    pts_file.write_text(json.dumps(np.column_stack([px, field_pts]).tolist()))
    out = tmp_path / "cam.json"
    r = _cli("vision", "calibrate-field", "--size", "1280x1024", "--points", str(pts_file),
             "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert np.allclose(CameraModel.load(out).pixel_to_field(truth.field_to_pixel(probe)), probe,
                       atol=1e-6)
    bad = _cli("vision", "calibrate-field", "--size", "1280x1024", "--point", "1,2,3,4",
               "--out", str(out))
    assert bad.returncode == 2 and ">= 4" in bad.stderr
