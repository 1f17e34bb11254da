"""The colour lookup table: classes from the marker definition, files, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from soccer.vision import marker
from soccer.vision.lut import ColorLut, LutError, build_lut, marker_lut


def test_marker_colours_classify_under_the_lighting_range() -> None:
    lut = marker_lut()
    for k, name in enumerate(marker.CLASS_NAMES):
        if k == marker.NONE:
            continue
        for gain in (0.7, 0.85, 1.0, 1.1):
            px = np.clip(np.array(marker.COLORS_BGR[name]) * gain, 0, 255).astype(np.uint8)
            assert lut.classify(px.reshape(1, 1, 3))[0, 0] == k, (name, gain)
    for bgr in [*marker.BACKGROUND_BGR.values(), (0, 0, 0), (255, 255, 255), (128, 128, 128)]:
        px = np.array(bgr, np.uint8).reshape(1, 1, 3)
        assert lut.classify(px)[0, 0] == marker.NONE, bgr


def test_build_from_samples_and_file_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(0)
    red = rng.normal((30, 30, 200), 5, (50, 3))
    grey = rng.normal((120, 120, 120), 5, (50, 3))
    lut = build_lut({marker.ORANGE: red}, [grey], bits=5)
    img = np.array([[[30, 30, 200], [120, 120, 120], [200, 30, 30]]], np.uint8)
    assert lut.classify(img).tolist() == [[marker.ORANGE, marker.NONE, marker.NONE]]
    path = tmp_path / "lut.npz"
    lut.save(path)
    back = ColorLut.load(path)
    assert back.bits == 5 and np.array_equal(back.table, lut.table)


def test_bad_tables_are_rejected(tmp_path) -> None:
    with pytest.raises(LutError, match="cannot read"):
        ColorLut.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(LutError):
        ColorLut.load(junk)
    with pytest.raises(LutError, match="length"):
        ColorLut(np.zeros(10, np.uint8), 6)
    with pytest.raises(LutError, match=">= 4 samples"):
        build_lut({marker.BLUE: np.zeros((2, 3))})
