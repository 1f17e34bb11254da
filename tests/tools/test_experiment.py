"""Experiment: short runs of the paper's scenario; the pfc-delay bound; the CLI and outputs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from soccer.simbot.sensor import SensorModel
from soccer.tools.experiment import Scenario, format_table, run_experiment, summarise


def test_pfc_delay_bound_on_a_short_run():
    sc = Scenario(controllers=("pfc-delay", "fuzzy"), seeds=3, settle_s=0.5)
    res = run_experiment(sc, keep_series=True)
    assert len(res) == 2 * 2 * 3
    by = {(r["controller"], r["delay_ms"]): [] for r in res}
    for r in res:
        by[(r["controller"], r["delay_ms"])].append(r["max_error_m"])
        assert len(r["series"]["t"]) == len(r["series"]["error_m"]) > 100
    # the paper's own figure for its controller at 800 ms: <= 8 cm; ours stays far below
    assert max(by[("pfc-delay", 800.0)]) <= 0.08
    assert max(by[("pfc-delay", 150.0)]) <= 0.03
    # conventional fuzzy on the measured pose degrades with the delay
    assert min(by[("fuzzy", 800.0)]) > 2 * max(by[("pfc-delay", 800.0)])
    rows = summarise(res)
    assert {r["controller"] for r in rows} == {"pfc-delay", "fuzzy"}
    assert "pfc-delay" in format_table(rows)


def test_deterministic_given_seed():
    sc = Scenario(controllers=("kanayama",), delays_s=(0.3,), seeds=1, settle_s=0.2, plant_hz=240)
    a = run_experiment(sc, keep_series=False)
    b = run_experiment(sc, keep_series=False)
    c = run_experiment(replace(sc, seed=5), keep_series=False)
    assert a == b and a[0]["max_error_m"] != c[0]["max_error_m"]


def test_a_run_draws_the_same_noise_whatever_else_is_in_the_sweep():
    """A run (delay, seed) has its own random stream: alone, beside other delays, or as
    one seed of many, it gives the same series (the bench live's offline side runs 150 ms
    with 800 and 2000 ms; the 150 ms reference must not move with them)."""
    base = Scenario(controllers=("pfc-delay",), delays_s=(0.15,), seeds=1, seed=1,
                    settle_s=0.2, plant_hz=240)
    alone = run_experiment(base)[0]
    crowd = run_experiment(replace(base, controllers=("pfc-delay", "pid"),
                                   delays_s=(0.8, 0.15), seeds=3, seed=0))
    same = [r for r in crowd if r["controller"] == "pfc-delay" and r["delay_ms"] == 150.0
            and r["seed"] == 1]
    assert len(same) == 1
    a, b = (np.asarray(r["series"]["error_m"]) for r in (alone, same[0]))
    k = min(len(a), len(b))  # the crowd runs longer (its 800 ms rows settle longer)
    assert k > 200 and np.array_equal(a[:k], b[:k])
    assert alone["max_error_m"] == same[0]["max_error_m"]
    other = [r for r in crowd if r["controller"] == "pfc-delay" and r["delay_ms"] == 150.0
             and r["seed"] == 2][0]
    assert not np.array_equal(a[:k], np.asarray(other["series"]["error_m"])[:k])


def test_sensor_delay_and_prefill():
    s = SensorModel(60.0, np.array([0.0, 0.5]), 0.0, 0.0, np.random.default_rng(0))
    for k in range(61):
        t = k / 60
        s.record(t, np.array([[t, 0.0, 0.0], [t, 0.0, 0.0]]))
    pose, tcap, _ = s.read(1.0)
    assert np.allclose(tcap, [1.0, 0.5]) and np.allclose(pose[:, 0], [1.0, 0.5])
    s2 = SensorModel(60.0, np.array([0.5]), 0.0, 0.0, np.random.default_rng(0))
    s2.record(0.0, np.array([[1.0, 2.0, 0.3]]))
    pose, tcap, _ = s2.read(0.1)  # before the first frame: the robot stood at its start
    assert tcap[0] < 0 and np.allclose(pose, [[1.0, 2.0, 0.3]])


@pytest.mark.timeout(120)
def test_cli_experiment_writes_json_and_plot(tmp_path):
    js, png = tmp_path / "e.json", tmp_path / "e.png"
    cmd = [sys.executable, "-m", "soccer.tools.cli", "experiment", "--controllers", "pfc-delay,pid",
           "--delays-ms", "150,800", "--seeds", "1", "--settle-s", "0.5", "--goal", "2,2,90",
           "--json", str(js), "--plot", str(png)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=110, check=True).stdout
    assert "pfc-delay" in out and "max cm" in out
    doc = json.loads(js.read_text())
    assert math.isclose(doc["scenario"]["goal"][2], math.pi / 2)
    keys = {"controller", "delay_ms", "seed", "max_error_m", "rms_error_m", "final_error_m",
            "final_heading_error_rad", "time_to_goal_s", "series"}
    assert len(doc["results"]) == 4 and keys <= set(doc["results"][0])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run([sys.executable, "-m", "soccer.tools.cli", "experiment",
                          "--controllers", "lqr"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "lqr" in bad.stderr + bad.stdout


def test_actuation_delay_modelled_by_the_predictor():
    """A radio hop of 5 ms: told about it, pfc-delay tracks about as if it were not there;
    not told, the error grows with the sensor delay (clean sensor, no slip: nothing else)."""
    base = Scenario(controllers=("pfc-delay",), delays_s=(0.8,), seeds=1, settle_s=0.5,
                    slip=0.0, noise_xy_m=0.0, noise_theta_rad=0.0)

    def worst(**kw):
        return max(r["max_error_m"] for r in run_experiment(replace(base, **kw), keep_series=False))

    none = worst()
    known = worst(actuation_delay_s=0.005)
    unknown = worst(actuation_delay_s=0.005, actuation_known=False)
    assert known < unknown / 2
    assert known < none + 0.002
    with pytest.raises(ValueError, match="actuation delay"):
        run_experiment(replace(base, actuation_delay_s=base.control_period_s), keep_series=False)


@pytest.mark.timeout(120)
def test_cli_paths_table_and_bad_path():
    cmd = [sys.executable, "-m", "soccer.tools.cli", "experiment", "--paths", "turn,short",
           "--delays-ms", "2000", "--seeds", "2"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=110, check=True).stdout
    rows = [ln for ln in out.splitlines() if ln.startswith("| turn") or ln.startswith("| short")]
    assert len(rows) == 2 and all("2/2 / 2/2" in r for r in rows), out
    bad = subprocess.run([*cmd[:4], "zigzag"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "zigzag" in bad.stderr + bad.stdout


def test_two_seconds_every_run_reaches_within_3_cm_and_pfc_delay_keeps_up():
    """Issue 12 item 5 on two of the varied paths (the full table: docs/control.md)."""
    from soccer.tools.ablation import path_scenario

    for name in ("back-diagonal", "reverse"):
        sc = replace(path_scenario(Scenario(), name), controllers=("pfc-delay", "kanayama"),
                     delays_s=(2.0,), seeds=4)
        rows = {r["controller"]: r for r in summarise(run_experiment(sc, keep_series=False))}
        for r in rows.values():
            assert r["reached"] == r["runs"] and r["max_error_m_worst"] <= 0.03, (name, r)
        assert rows["pfc-delay"]["max_error_m_mean"] <= 1.1 * rows["kanayama"]["max_error_m_mean"]


def test_cli_scenario_honours_an_explicit_delays_ms(tmp_path):
    """Issue 12 item 5: `--scenario NAME --delays-ms 150,800` runs those two delays (it ran
    150, 800 and 2000 ms: the explicit value equal to the paper's default was taken for
    none); without --delays-ms the scenario table's 150, 800, 2000 ms."""
    js = tmp_path / "s.json"
    base = [sys.executable, "-m", "soccer.tools.cli", "experiment", "--scenario", "pass",
            "--json", str(js)]
    subprocess.run([*base, "--delays-ms", "150,800"], capture_output=True, text=True,
                   timeout=110, check=True)
    assert [r["delay_ms"] for r in json.loads(js.read_text())["runs"]] == [150, 800]
    subprocess.run(base, capture_output=True, text=True, timeout=110, check=True)
    assert [r["delay_ms"] for r in json.loads(js.read_text())["runs"]] == [150, 800, 2000]


def test_paper_table_identical_with_the_services_avoidance_on():
    """The paper's experiment runs each robot alone on its world with the service's
    avoidance on: every number as with it off, the diverging controllers included (the
    carrot's leash waited for PID's robot and changed its row: 11.3 -> 153.7 cm at 150 ms)."""
    keys = ("max_error_m", "rms_error_m", "final_error_m", "time_to_goal_s")
    base = Scenario(controllers=("pid", "pfc", "pfc-delay"), delays_s=(0.15, 0.8), seeds=1)
    on = run_experiment(base, keep_series=False)
    off = run_experiment(replace(base, avoid="off"), keep_series=False)
    assert [[r[k] for k in keys] for r in on] == [[r[k] for k in keys] for r in off]
