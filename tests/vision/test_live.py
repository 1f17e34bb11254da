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
