"""`soccer-host bench control` on a tiny run: every figure is there and is a real time."""

from __future__ import annotations

import math

from soccer.tools.bench.control import bench_controllers, format_bench


def test_bench_control_reports_the_step_the_loop_and_a_replan() -> None:
    res = bench_controllers([2], repeat=5, delay_s=0.15)
    rp = res["replan"]["2"]
    for key in ("tabulate_ms", "tabulate_numpy_ms", "replan_tick_ms", "replan_tick_p50_ms"):
        assert math.isfinite(rp[key]) and rp[key] > 0.0, (key, rp)
    assert rp["replan_tick_ms"] <= rp["replan_tick_p50_ms"]
    assert res["loop_step_us"]["2"] > 0.0 and res["loop_step_avoid_us"]["2"] > 0.0
    text = format_bench(res)
    assert "replan: a 50 s reference tabulated in" in text and "2 robots" in text
