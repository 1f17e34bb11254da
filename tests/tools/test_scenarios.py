"""Many-robot offline scenarios (soccer/tools/scenarios.py) on ControlLoop + World with
contact. Must-show 3 of issue 12: the 22-robot mirror swap at 150 and 800 ms has no
contact and every robot arrives."""

from __future__ import annotations

from dataclasses import replace

import pytest

from soccer.kernel.field import ROBOT_RADIUS_M
from soccer.tools.scenarios import RunConfig, run_scenario

KEYS = ("contacts", "closest_m", "all_at_goal_s", "at_goal", "free_max_error_m",
        "free_rms_error_m", "final_goal_error_m", "final_heading_error_rad")


@pytest.mark.parametrize("delay_s", [0.15, 0.8])
def test_22_robot_swap_no_contact_all_arrive(delay_s: float) -> None:
    r = run_scenario("swap22", RunConfig(delay_s=delay_s))
    assert r["contacts"] == 0, r
    assert r["closest_m"] > 2 * ROBOT_RADIUS_M + 0.001, r
    assert r["at_goal"] == 22 and r["all_at_goal_s"] is not None, r


def test_without_avoidance_the_swap_crashes() -> None:
    r = run_scenario("swap6", RunConfig(avoid="off", max_time_s=10.0))
    assert r["contacts"] > 10 and r["closest_m"] < 0.076


@pytest.mark.parametrize("name", ["swap6", "cross", "pass"])
def test_scenarios_at_150_ms(name: str) -> None:
    r = run_scenario(name, RunConfig(delay_s=0.15))
    assert r["contacts"] == 0 and r["at_goal"] == r["driven"], r
    assert r["free_max_error_m"] < 0.03, r


def test_occupied_goal_ends_blocked_without_contact() -> None:
    r = run_scenario("occupied", RunConfig(delay_s=0.8))
    assert r["contacts"] == 0 and r["final_states"] == ["blocked"], r
    assert r["closest_m"] > 2 * ROBOT_RADIUS_M + 0.03


def test_single_robot_numbers_do_not_change_with_avoidance() -> None:
    """Nothing in its way: the avoiding loop drives exactly like the plain one."""
    base = RunConfig(delay_s=0.8)
    on = run_scenario("single", base)
    off = run_scenario("single", replace(base, avoid="off"))
    exact = [k for k in KEYS if k != "free_rms_error_m"]
    assert {k: on[k] for k in exact} == {k: off[k] for k in exact}
    # the avoiding loop has no reference before its first tick (one sample fewer)
    assert on["free_rms_error_m"] == pytest.approx(off["free_rms_error_m"], rel=0.01)


@pytest.mark.parametrize("name,delay_s", [("swap22", 0.8), ("cross", 0.15), ("swap6", 0.8),
                                          ("swap6", 2.0)])
def test_two_instances_exchanging_intent_do_not_touch(name: str, delay_s: float) -> None:
    """Issue 12: control split over two instances, each avoiding the other's robots from
    their intent (soccer/control/peers.py, handed over a tick late as zenoh would), not
    their extrapolated delayed poses: no contact, all arrive. Without the intent these
    runs touch (10, 2, 4 and 4 contacts, docs/control.md)."""
    r = run_scenario(name, RunConfig(delay_s=delay_s, instances=2))
    assert r["instances"] == 2
    assert r["contacts"] == 0 and r["closest_m"] > 2 * ROBOT_RADIUS_M + 0.02, r
    assert r["at_goal"] == r["driven"] and r["all_at_goal_s"] is not None, r


def test_two_instances_without_intent_touch() -> None:
    """The measured gap the intent closes (the fall-back when no fresh intent comes)."""
    r = run_scenario("swap6", RunConfig(delay_s=0.8, instances=2, intent=False))
    assert r["contacts"] > 0, r
