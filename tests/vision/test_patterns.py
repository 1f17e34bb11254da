"""Marker patterns as data (issue 16.2): the project's marker and the SSL 2010 standard
pattern, on rendered fields and on ssl-vision's own pattern sheet."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from soccer.simbot.camera import Renderer, RenderParams
from soccer.tools.bench.vision import SCENARIOS, accuracy
from soccer.vision import marker
from soccer.vision.detect import ColorDetector
from soccer.vision.geometry import CameraModel
from soccer.vision.lut import build_lut_clusters, marker_lut, samples_from_clicks

DATA = Path(__file__).parent / "data"
SHEET = DATA / "ssl_standard2010_16.png"


def sheet_model() -> CameraModel:
    """The pattern sheet as a camera: 1 px per mm, field y up, pixel (0, 0) at (0, 0.799)."""
    hom = np.array([[1000.0, 0, 0], [0, -1000.0, 799.0], [0, 0, 1]])
    return CameraModel(800, 800, homography=hom)


def sheet_clicks() -> list[tuple[float, float, str]]:
    """What a user clicks on the sheet: centres, spots, carpet, black body, yellow bar."""
    clicks: list[tuple[float, float, str]] = []
    for tid in range(16):
        oy, ox = (200 * v for v in divmod(tid, 4))
        clicks += [(ox + 100, oy + 89, "blue"), (ox + 10, oy + 190, "field"),
                   (ox + 100, oy + 160, "other"), (ox + 195, oy + 120, "line")]
        if tid in (0, 9):  # two tiles are enough for the spot colours
            _t, spots = marker.SSL2010.encode_id(tid)
            for (dx, dy), s in zip(marker.SSL2010.spot_offsets() * 1000, spots, strict=True):
                clicks.append((ox + 100 - dy, oy + 89 - dx, "pink" if s == marker.PINK
                               else "green"))
    return clicks


def test_ssl_sheet_decodes_all_16_ids_facing_up() -> None:
    img = cv2.imread(str(SHEET), cv2.IMREAD_COLOR)
    assert img is not None
    lut = build_lut_clusters(samples_from_clicks(img, sheet_clicks(), 3))
    det = ColorDetector(sheet_model(), lut, pattern=marker.SSL2010).detect(img)
    assert sorted(det.ids.tolist()) == list(range(16)) and len(det.unknown_team) == 0
    for rid, (x, y, th) in zip(det.ids, det.poses, strict=True):
        oy, ox = (0.2 * v for v in divmod(int(rid), 4))
        assert np.hypot(x - (ox + 0.100), y - (0.799 - oy - 0.089)) < 0.003
        assert abs(th - math.pi / 2) < math.radians(1.5)
    # the project's pattern cannot read this sheet: wrong sizes, so no ids at all
    assert len(ColorDetector(sheet_model(), lut).detect(img).ids) == 0


def test_rendered_ssl2010_field_22_robots() -> None:
    """Must-show: a rendered SSL-2010 field, 22 robots identified, p95 <= 5 mm / 1.5 deg."""
    s = accuracy(frames=12, seed=7, **SCENARIOS["ssl2010"])  # type: ignore[arg-type]
    assert s["visible_robots"] >= 12 * 20
    assert s["missed_visible"] == 0 and s["wrong_id"] == 0
    assert s["pos_err_p95_mm"] <= 5.0 and s["heading_err_p95_deg"] <= 1.5


def test_every_ssl_id_on_the_virtual_camera() -> None:
    model = CameraModel.virtual(1280, 1024)
    rend = Renderer(model, RenderParams(pattern="ssl2010"))
    det = ColorDetector(model, marker_lut(), pattern=marker.SSL2010)
    ids = np.arange(32)
    xy = np.stack(np.meshgrid(np.linspace(-0.7, 2.7, 8), np.linspace(-0.3, 2.3, 4)),
                  -1).reshape(-1, 2)
    poses = np.column_stack([xy, np.linspace(-3.1, 3.1, 32)])
    d = det.detect(rend.render(poses, ids, None, np.random.default_rng(1)))
    assert sorted(d.ids.tolist()) == ids.tolist()


def test_pattern_json_round_trip_and_errors(tmp_path) -> None:
    for spec in marker.PATTERNS.values():
        p = tmp_path / f"{spec.name}.json"
        p.write_text(json.dumps(spec.to_dict()))
        back = marker.load_pattern(p)
        assert back == spec and np.array_equal(back.code_table, spec.code_table)
    assert marker.load_pattern("ssl2010") is marker.SSL2010
    bad = marker.SSL2010.to_dict()
    for key, value, msg in (
        ("spot_angles_deg", [10, 100, 190, 280], "widest gap"),
        ("codes", ["PGPP", "PGPP"], "share"),
        ("codes", ["PGPX"], "green/pink"),
        ("spot_distance_m", 0.01, "overlap"),
        ("center_radius_m", float("nan"), "center_radius_m"),
    ):
        d = dict(bad, **{key: value})
        with pytest.raises(marker.PatternError, match=msg):
            marker.MarkerSpec.from_dict(d)
    (tmp_path / "junk.json").write_text("{not json")
    for name in ("nosuch", str(tmp_path / "junk.json")):
        with pytest.raises(marker.PatternError):
            marker.load_pattern(name)


def test_project_pattern_is_the_module_marker() -> None:
    for rid in range(32):
        assert marker.PROJECT.encode_id(rid) == marker.encode_id(rid)
        assert marker.PROJECT.decode_id(*marker.encode_id(rid)) == rid
    assert np.allclose(marker.PROJECT.template_points(), marker.template_points())
