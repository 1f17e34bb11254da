"""`soccer-host bench loop` end to end on a tiny run: real router, control and echo
processes; checks the report's shape and that every frame got its answer (no timing
asserts: speed is read from the printed numbers, not tested). One message a frame in
each direction now (a DetectionFrame in, a CmdBatch or the echo's answer out)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from soccer.tools.bench.loop import run_bench

pytestmark = pytest.mark.timeout(120)


def test_bench_loop_reports_floor_and_pipeline(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    res = run_bench(
        robots=2, rate_hz=60.0, seconds=0.5, sweep=[], align=True, json_path=out, pin=True,
        cost_ticks=40,  # (the sweep drops its first 20 hot and 5 cold ticks)
    )
    assert json.loads(out.read_text())["runs"][0]["robots"] == 2
    floor = res["floor"]
    assert floor["sent"] == 30 and floor["answered"] == floor["sent"]
    fl = floor["latency_ms"]
    assert 0 < fl["p50"] <= fl["p99"] <= fl["max"]
    run = res["runs"][0]
    assert run["frames_sent"] == 30 and run["frames_used"] + run["superseded"] == 30
    assert run["frames_used"] > 0 and run["batches_received"] >= run["frames_used"]
    assert set(run["ratio_to_floor"]) == {"p50", "p99"}
    lat = run["latency_ms"]
    assert all(math.isfinite(lat[k]) and lat[k] > 0 for k in ("p50", "p99", "max"))
    assert [c["robots"] for c in res["tick_cost"]] == [8, 16, 22, 32]
    for c in res["tick_cost"]:  # hot, after a period asleep, after a period spinning
        assert all(c[k] > 0 for k in ("p50_ms", "cold_p50_ms", "busy_wait_p50_ms"))
