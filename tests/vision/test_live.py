"""End to end with simbot: its virtual camera's frames -> vision's poses vs sim truth."""

from __future__ import annotations

import pytest

from soccer.tools.bench.vision_live import run_live


@pytest.mark.slow
def test_simbot_camera_to_vision_poses(tmp_path) -> None:
    res = run_live(robots=6, seconds=3.0, delay_ms=100.0, noise_mm=0.0, noise_deg=0.0,
                   fps=30.0, log_dir=tmp_path)
    print(res)
    assert res["frames_with_poses"] >= 10, res
    assert res["wrong_id"] == 0
    assert res["poses_per_frame_mean"] >= 5.5  # every robot in (almost) every frame
    assert res["pos_err_p95_mm"] <= 5.0
    assert res["heading_err_p95_deg"] <= 1.5
    # stamps are consistent: published after the simulated delay, not before
    assert 0.0 <= res["added_latency_p50_ms"] < 1000.0


@pytest.mark.slow
def test_simbot_draws_the_ssl_pattern_and_vision_decodes_its_ids(tmp_path) -> None:
    """simbot and vision both on `--pattern ssl2010` (what `up --pattern ssl2010` runs):
    every robot is found with its own id (ids 0..7 cover codes with 0..4 pink spots)."""
    res = run_live(robots=8, seconds=3.0, delay_ms=100.0, noise_mm=0.0, noise_deg=0.0,
                   fps=30.0, log_dir=tmp_path, pattern="ssl2010")
    print(res)
    assert res["pattern"] == "ssl2010"
    assert res["frames_with_poses"] >= 10, res
    assert res["wrong_id"] == 0
    assert res["poses_per_frame_mean"] >= 7.5, res
    assert res["pos_err_p95_mm"] <= 5.0
    assert res["heading_err_p95_deg"] <= 1.5
