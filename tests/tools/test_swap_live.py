"""Must-show 2 of issue 12, live: `up --robots 6` (simbot, virtual camera, vision, control,
radio over UDP, web), mirrored goals over REST; every robot arrives and the centres never
come closer than 73 mm (from soccer/sim/truth); the same with control split over two
instances that see each other through zenoh (poses, and each other's intent). Heavy: run
under `flock /tmp/soccer-heavy.lock`.

The two-instance variant was skipped: it stalled (not all arrived in 60 s) in 1 of 2
full-suite runs. Measured under a CPU hog (`soccer-host bench swap --split yes`): the control
instance of `up` died about 10 s in (soccer/control/refbank.py, a compaction during a
replan copied a table with the wrong length, after the stale <-> tracking cycles a loaded
machine causes), and the remaining contacts came from robots that fell behind their carrots
while simbot was starved (fixed by the carrot's leash and the disks enlarged by the measured
tracking error, soccer/control/avoid.py; docs/control.md)."""

from __future__ import annotations

import pytest

from soccer.tools.bench.swap import run_swap

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("split", [False, True], ids=["one-instance", "two-instances"])
def test_live_mirror_swap_of_six(split: bool) -> None:
    r = run_swap(6, split=split, delay_ms=150.0, timeout_s=60.0)
    assert "error" not in r, r
    assert r["all_arrived_s"] is not None, r
    assert r["closest_m"] >= 0.073, r
    assert r["contacts"] == 0, r
    print(r)
