"""`soccer-host bench web` runs end to end and reports every number (tiny, not timed)."""

from __future__ import annotations

import json
import math


def test_bench_web_smoke(tmp_path):
    from soccer.tools.bench.web import run

    out = tmp_path / "bench.json"
    r = run(json_path=out, clients=2, robots=3, rate_hz=30.0, seconds=1.0, puts=10,
            warmup_s=0.5)
    assert json.loads(out.read_text()) == r
    assert r["ws_lag_ms"]["samples"] > 0 and r["ws_frames_per_s_per_client"]["min"] > 0
    assert r["goal_put_ms"]["n"] == 10 and r["goal_put_to_zenoh_ms"]["n"] == 10
    assert 0.0 < r["web_cpu_share"] and math.isfinite(r["goal_put_ms"]["p99"])
