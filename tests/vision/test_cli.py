"""CLI: bench vision prints numbers and writes JSON; calibrate-colors writes a table."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from soccer.vision import marker
from soccer.vision.lut import ColorLut
from tests.conftest import REPO


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "soccer.tools.cli", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


def test_bench_vision_prints_and_writes_json(tmp_path) -> None:
    out = tmp_path / "b.json"
    r = _cli("bench", "vision", "--frames", "5", "--accuracy-frames", "5", "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "1280x1024" in r.stdout and "640x480" in r.stdout and "naive" in r.stdout
    res = json.loads(out.read_text())
    t = {(d["width"], d["height"]): d for d in res["timing"]}
    assert t[(1280, 1024)]["lut_ms_median"] > 0 and t[(1280, 1024)]["naive_ms_median"] > 0
    assert t[(1280, 1024)]["lut_robots_per_frame"] == 22
    assert res["accuracy_1280x1024"]["wrong_id"] == 0


def test_calibrate_colors_from_marker_and_from_samples(tmp_path) -> None:
    out = tmp_path / "m.npz"
    r = _cli("vision", "calibrate-colors", "--out", str(out), "--bits", "5")
    assert r.returncode == 0, r.stderr
    lut = ColorLut.load(out)
    px = np.array([[marker.COLORS_BGR["pink"]]], np.uint8)
    assert lut.bits == 5 and lut.classify(px)[0, 0] == marker.PINK
    rng = np.random.default_rng(0)
    rows = ["class,b,g,r"]
    for name, bgr in (("orange", (10, 120, 250)), ("none", (60, 60, 60))):
        rows += [f"{name}," + ",".join(str(int(v)) for v in rng.normal(bgr, 4)) for _ in range(30)]
    samples = tmp_path / "s.csv"
    samples.write_text("\n".join(rows))
    out2 = tmp_path / "s.npz"
    r = _cli("vision", "calibrate-colors", "--samples", str(samples), "--out", str(out2))
    assert r.returncode == 0, r.stderr
    lut2 = ColorLut.load(out2)
    assert lut2.classify(np.array([[[10, 120, 250], [60, 60, 60]]], np.uint8)).tolist() == [
        [marker.ORANGE, marker.NONE]]
    samples.write_text("purple,1,2,3\n")
    bad = _cli("vision", "calibrate-colors", "--samples", str(samples), "--out", str(out2))
    assert bad.returncode == 2 and "bad samples" in bad.stderr
