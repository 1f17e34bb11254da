"""Dim light, blur and a tilted camera at once (issue 16, item 3): the second pass."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from soccer.kernel.field import FIELD
from soccer.simbot.camera import Renderer
from soccer.tools.bench.vision import SCENARIOS, make_scene, second_pass
from soccer.vision.detect import ColorDetector, DetectorParams
from soccer.vision.lut import GainAdaptiveLut


def test_second_pass_finds_dim_blurred_tilted_markers_without_a_wrong_id() -> None:
    s = second_pass(frames=8, scenario="dim_blur_tilted", seed=31)  # the same frames twice
    one, two = s["without"], s["with"]
    print(one, two)
    assert one["detected_pct"] < 85  # the known gap (docs/vision.md: 70.9 %)
    assert two["detected_pct"] >= 97
    assert one["wrong_id"] == two["wrong_id"] == 0
    assert two["pos_err_p95_mm"] <= 5.0 and two["heading_err_p95_deg"] <= 1.5
    assert two["ball_missed"] == 0


def test_second_pass_changes_nothing_on_a_clean_frame() -> None:
    """Every marker decodes in the first pass: the result is the first pass's."""
    model = SCENARIOS["tilted"]["model"]
    rend = Renderer(model, replace(SCENARIOS["dim"]["params"], light_gain=1.0))  # type: ignore[arg-type]
    rng = np.random.default_rng(5)
    sc = make_scene(rng, edge_robots=0)
    img = rend.render(sc.poses, sc.ids, sc.ball, rng)
    lut = GainAdaptiveLut()
    a = ColorDetector(model, lut, DetectorParams(second_pass=False), fld=FIELD).detect(img)  # type: ignore[arg-type]
    b = ColorDetector(model, lut, fld=FIELD).detect(img)  # type: ignore[arg-type]
    assert len(a.ids) == len(sc.ids)
    assert np.array_equal(a.ids, b.ids) and np.array_equal(a.poses, b.poses)
    assert a.ball is not None and b.ball is not None and np.array_equal(a.ball, b.ball)
