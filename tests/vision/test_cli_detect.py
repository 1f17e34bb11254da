"""CLI: `vision detect` (issue 16.5), `calibrate-colors` from clicks (16.1),
`calibrate-field` with the lens from straight lines (16.6)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import cv2
import numpy as np

from soccer.kernel.field import FIELD
from soccer.simbot.camera import Renderer, RenderParams
from soccer.vision import marker
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import ColorLut
from tests.conftest import REPO
from tests.vision.test_patterns import SHEET, sheet_clicks, sheet_model


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "soccer.tools.cli", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


def test_detect_prints_robots_ball_and_writes_an_overlay(tmp_path) -> None:
    model = CameraModel.mounted(1280, 1024)
    cal = tmp_path / "cam.json"
    model.save(cal)
    poses = np.array([[0.5, 0.5, 0.3], [2.0, 1.8, -2.0]])
    img = Renderer(model, RenderParams()).render(poses, [4, 19], [1.2, 0.9],
                                                 np.random.default_rng(0))
    off = marker.spot_offsets()[1]  # hide a spot of robot 19: it has no id, still a robot
    c, s = math.cos(-2.0), math.sin(-2.0)
    spot = model.field_to_pixel([[2.0 + c * off[0] - s * off[1], 1.8 + s * off[0] + c * off[1]]])
    cv2.circle(img, tuple(int(v) for v in spot[0]), 5, marker.BACKGROUND_BGR["plate"], -1)
    frame, out, ov = tmp_path / "f.png", tmp_path / "d.json", tmp_path / "o.png"
    cv2.imwrite(str(frame), img)
    r = _cli("vision", "detect", str(frame), "--calibration", str(cal), "--json", str(out),
             "--overlay", str(ov))
    assert r.returncode == 0, r.stderr
    rep = json.loads(out.read_text())
    assert set(rep) >= {"ball", "robots"}
    assert np.allclose(rep["ball"]["field"], [1.2, 0.9], atol=0.005)
    uv = model.field_to_pixel([[1.2, 0.9]], marker.BALL_RADIUS_M)[0]
    assert np.allclose(rep["ball"]["pixel"], uv, atol=1.0)
    by_id = {rb["id"]: rb for rb in rep["robots"]}
    assert set(by_id) == {4, None}
    assert by_id[4]["team"] == "blue" and abs(by_id[4]["theta"] - 0.3) < 0.03
    assert np.allclose(by_id[4]["field"], [0.5, 0.5], atol=0.004)
    assert by_id[None]["team"] == "yellow" and by_id[None]["theta"] is None
    assert np.allclose(by_id[None]["field"], [2.0, 1.8], atol=0.005)
    over = cv2.imread(str(ov))
    assert over is not None and over.shape == img.shape and np.any(over != img)


def test_detect_rejects_bad_input_with_one_line(tmp_path) -> None:
    (tmp_path / "x.png").write_bytes(b"not a png")
    for args in (["nosuch.png"], [str(tmp_path / "x.png")],
                 [str(SHEET), "--pattern", "nosuch"],
                 [str(SHEET), "--calibration", str(tmp_path / "none.json")]):
        r = _cli("vision", "detect", *args, "--json", str(tmp_path / "o.json"))
        assert r.returncode == 2 and r.stderr.startswith("error:"), (args, r.stderr)
        assert "Traceback" not in r.stderr


def test_calibrate_colors_from_clicks_then_detect_the_ssl_sheet(tmp_path) -> None:
    clicks = tmp_path / "clicks.csv"
    clicks.write_text("u,v,class\n" + "".join(f"{u},{v},{c}\n" for u, v, c in sheet_clicks()))
    lut = tmp_path / "sheet.npz"
    r = _cli("vision", "calibrate-colors", "--image", str(SHEET), "--samples", str(clicks),
             "--out", str(lut))
    assert r.returncode == 0, r.stderr
    table = ColorLut.load(lut)
    img = cv2.imread(str(SHEET))
    assert table.classify(img[190:191, 10:11])[0, 0] == marker.NONE  # carpet
    cal = tmp_path / "sheet.json"
    sheet_model().save(cal)
    out = tmp_path / "d.json"
    r = _cli("vision", "detect", str(SHEET), "--calibration", str(cal), "--colors", str(lut),
             "--pattern", "ssl2010", "--anywhere", "--json", str(out))
    assert r.returncode == 0, r.stderr
    ids = sorted(rb["id"] for rb in json.loads(out.read_text())["robots"])
    assert ids == list(range(16))
    # a click outside the image or of an unknown class: one clear line
    clicks.write_text("5000,3,blue\n")
    r = _cli("vision", "calibrate-colors", "--image", str(SHEET), "--samples", str(clicks),
             "--out", str(lut))
    assert r.returncode == 2 and "outside" in r.stderr
    clicks.write_text("5,3,purple\n")
    r = _cli("vision", "calibrate-colors", "--image", str(SHEET), "--samples", str(clicks),
             "--out", str(lut))
    assert r.returncode == 2 and "purple" in r.stderr


def test_calibrate_field_fits_the_lens_from_straight_lines(tmp_path) -> None:
    truth = CameraModel.mounted(1280, 1024, k1=-0.12, k2=0.02)
    rng = np.random.default_rng(5)
    rows = []
    for n, y in enumerate((FIELD.y_min + 0.05, 1.0, FIELD.y_max - 0.05)):
        xs = np.linspace(FIELD.x_min + 0.05, FIELD.x_max - 0.05, 12)
        uv = truth.field_to_pixel(np.column_stack([xs, np.full(12, y)]), 0.0)
        rows += [f"h{n},{u:.2f},{v:.2f}" for u, v in uv + rng.normal(0, 0.3, uv.shape)]
    for n, x in enumerate((FIELD.x_min + 0.05, 1.0, FIELD.x_max - 0.05)):
        ys = np.linspace(FIELD.y_min + 0.05, FIELD.y_max - 0.05, 10)
        uv = truth.field_to_pixel(np.column_stack([np.full(10, x), ys]), 0.0)
        rows += [f"v{n},{u:.2f},{v:.2f}" for u, v in uv + rng.normal(0, 0.3, uv.shape)]
    lines = tmp_path / "lines.csv"
    lines.write_text("\n".join(rows) + "\n")
    g = np.stack(np.meshgrid(np.linspace(-0.9, 2.9, 9), np.linspace(-0.5, 2.5, 7)),
                 -1).reshape(-1, 2)
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps(np.hstack([truth.field_to_pixel(g), g]).tolist()))
    out = tmp_path / "cam.json"
    r = _cli("vision", "calibrate-field", "--size", "1280x1024", "--points", str(pts),
             "--line-points", str(lines), "--out", str(out))
    assert r.returncode == 0, r.stderr
    rms_mm = float(r.stdout.split("RMS field error")[1].split("mm")[0])
    assert rms_mm < 2.0, r.stdout
    r0 = _cli("vision", "calibrate-field", "--size", "1280x1024", "--points", str(pts),
              "--out", str(tmp_path / "flat.json"))
    assert float(r0.stdout.split("RMS field error")[1].split("mm")[0]) > 10 * rms_mm
