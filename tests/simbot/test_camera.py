"""The virtual camera renderer: geometry, marker colours, effects, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from soccer.simbot.camera import CameraModel, Renderer, RenderParams, render_frame, visible
from soccer.vision import marker

CLEAN = RenderParams(pixel_noise_std=0.0, blur_sigma_px=0.0, lighting_gradient=0.0,
                     field_lines=False)


def _px(model: CameraModel, xy: list[float]) -> tuple[int, int]:
    u, v = model.field_to_pixel([xy])[0]
    return int(round(v)), int(round(u))


def test_frame_shape_and_marker_colours_at_their_field_positions() -> None:
    model = CameraModel.virtual(1280, 1024)
    img = render_frame([[0.0, 0.0, 0.0]], [21], [1.0, 1.0], model,
                       np.random.default_rng(0), CLEAN)
    assert img.shape == (1024, 1280, 3) and img.dtype == np.uint8
    team, spots = marker.encode_id(21)
    assert team == marker.YELLOW
    assert tuple(img[_px(model, [0.0, 0.0])]) == marker.COLORS_BGR["yellow"]
    for off, sc in zip(marker.spot_offsets(), spots, strict=True):
        assert tuple(img[_px(model, list(off))]) == marker.COLORS_BGR[marker.CLASS_NAMES[sc]]
    assert tuple(img[_px(model, [1.0, 1.0])]) == marker.COLORS_BGR["orange"]
    assert tuple(img[_px(model, [0.5, 0.5])]) == marker.BACKGROUND_BGR["field"]
    # plate corner area is dark
    assert tuple(img[_px(model, [0.03, 0.0])]) == marker.BACKGROUND_BGR["plate"]


def test_heading_rotates_the_pattern_counter_clockwise() -> None:
    model = CameraModel.virtual(1280, 1024)
    img = render_frame([[0.0, 0.0, np.pi / 2]], [1], None, model, np.random.default_rng(0), CLEAN)
    # id 1: only spot 0 (front-left, +57 deg) is pink; heading +90 deg -> spot at 147 deg
    a = np.radians(57.0 + 90.0)
    xy = [marker.SPOT_DISTANCE_M * np.cos(a), marker.SPOT_DISTANCE_M * np.sin(a)]
    assert tuple(img[_px(model, xy)]) == marker.COLORS_BGR["pink"]


def test_effects_change_pixels_but_are_deterministic_for_a_seed() -> None:
    model = CameraModel.virtual(640, 480)
    prm = RenderParams(pose_noise_m=0.002, pose_noise_rad=0.01)
    poses = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]
    a = render_frame(poses, [0, 5], [2.0, 0.0], model, np.random.default_rng(7), prm)
    b = render_frame(poses, [0, 5], [2.0, 0.0], model, np.random.default_rng(7), prm)
    c = render_frame(poses, [0, 5], [2.0, 0.0], model, np.random.default_rng(8), prm)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # lighting gradient: the background is darker bottom-right than top-left
    clean = Renderer(model, RenderParams(pixel_noise_std=0.0, field_lines=False))
    bg = clean.background.astype(int).sum(axis=2)
    assert bg[10, 10] > bg[-10, -10] + 30


def test_visible_and_bad_ids() -> None:
    model = CameraModel.virtual(1280, 1024)
    vis = visible([[0.0, 0.0, 0.0], [-0.99, 0.0, 0.0], [10.0, 10.0, 0.0]], model)
    assert vis.tolist() == [True, False, False]
    with pytest.raises(ValueError):
        render_frame([[0.0, 0.0, 0.0]], [32], None, model, np.random.default_rng(0))
    with pytest.raises(ValueError):
        render_frame([[0.0, 0.0, 0.0]], [1, 2], None, model, np.random.default_rng(0))


def test_model_json_round_trip(tmp_path) -> None:
    model = CameraModel.virtual(1280, 1024)
    path = tmp_path / "cam.json"
    model.save(path)
    back = CameraModel.load(path)
    pts = np.array([[0.0, 0.0], [2.0, 2.0], [-1.0, 2.6]])
    assert np.allclose(back.field_to_pixel(pts), model.field_to_pixel(pts))
    assert np.allclose(back.pixel_to_field(model.field_to_pixel(pts)), pts)
