"""The ablation table of docs/control.md: one controller option or scenario change per row.

`soccer-host experiment --ablation` prints it (markdown). Pure (simulated time only).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from soccer.control.controllers import ControlParams
from soccer.tools.experiment import Scenario, run_experiment, summarise

# pfc-delay before the ZE/ZE rule, the gain_theta 8 and the lateral fade at rest
PREVIOUS: dict[str, Any] = {"pfc_ze_rule": False, "pfc_gain_theta": 4.0,
                            "pfc_lateral_fade_mps": 0.0}

# (controller, label, ControlParams overrides, Scenario overrides)
ROWS: list[tuple[str, str, dict[str, Any], dict[str, Any]]] = [
    ("pfc", "literal (default): tangent E_theta, absolute, MOM, eq. (10)", {}, {}),
    ("pfc", "E_theta = bearing to Y_r(k+1)", {"heading_error": "point"}, {}),
    ("pfc", "incremental outputs", {"fuzzy_output": "incremental"}, {}),
    ("pfc", "no eq. (10) compensation", {"pfc_compensation": "none"}, {}),
    ("pfc", "control period 1/30 s, camera 30 fps", {},
     {"camera_fps": 30.0, "control_period_s": 1 / 30}),
    ("pfc", "slower reference, 0.4 m/s", {}, {"ref_max_speed": 0.4}),
    ("fuzzy", "default (measured pose)", {}, {}),
    ("fuzzy", "E_theta = bearing to Y_r(k+1)", {"heading_error": "point"}, {}),
    ("fuzzy", "incremental outputs", {"fuzzy_output": "incremental"}, {}),
    ("pid", "target = final goal", {"pid_target": "goal"}, {}),
    ("pfc-delay", "default", {}, {}),
    ("pfc-delay", "unfiltered correction (gain 1)", {"correction_gain": 1.0}, {}),
    ("pfc-delay", "heading correction gain 0.2 (position 0.5)", {"correction_gain_theta": 0.2},
     {}),
    ("pfc-delay", "Table I as printed (no ZE/ZE rule)", {"pfc_ze_rule": False}, {}),
    ("pfc-delay", "model: 4 sub-steps per period", {"model_substeps": 4}, {}),
    ("pfc-delay", "previous version", PREVIOUS, {}),
    ("pfc-delay", "predict 30 ms further (motor lag)", {"pfc_lead_s": 0.03}, {}),
    ("pfc-delay", "literal eq. (9)/(10) predictor", {"pfc_delay_aware": False}, {}),
    ("pfc-delay", "no reference feedforward", {"pfc_feedforward": False}, {}),
    ("pfc-delay", "no lateral correction", {"pfc_lateral_gain": 0.0}, {}),
    ("pfc-delay", "max criterion (mom) output, Table I as printed",
     {"pfc_method": "mom", "pfc_ze_rule": False}, {}),
    ("pfc-delay", "max criterion (mom) output", {"pfc_method": "mom"}, {}),
    ("pfc-delay", "weighted set centres output", {"pfc_method": "weighted"}, {}),
    ("pfc-delay", "unscaled inputs (gain_theta 1)", {"pfc_gain_theta": 1.0}, {}),
    ("pfc-delay", "gain_theta 4 (previous)", {"pfc_gain_theta": 4.0}, {}),
    ("pfc-delay", "lateral term kept at rest (no fade)", {"pfc_lateral_fade_mps": 0.0}, {}),
    ("pfc-delay", "slip 0", {}, {"slip": 0.0}),
    ("pfc-delay", "slip 0, previous version", PREVIOUS, {"slip": 0.0}),
    ("pfc-delay", "slip 0, Table I as printed", {"pfc_ze_rule": False}, {"slip": 0.0}),
    ("pfc-delay", "slip 0, model 4 sub-steps", {"model_substeps": 4}, {"slip": 0.0}),
    ("pfc-delay", "slip 0, pose noise 0", {}, {"slip": 0.0, "noise_xy_m": 0.0,
                                               "noise_theta_rad": 0.0}),
    ("pfc-delay", "slip 0, pose noise 0, previous version", PREVIOUS,
     {"slip": 0.0, "noise_xy_m": 0.0, "noise_theta_rad": 0.0}),
    ("pfc-delay", "slip 0, pose noise 0, previous version, model 8 sub-steps",
     {**PREVIOUS, "model_substeps": 8},
     {"slip": 0.0, "noise_xy_m": 0.0, "noise_theta_rad": 0.0}),
    ("pfc-delay", "slip x sqrt(10) (3 % per 10 ms)", {}, {"slip": 0.0949}),
    ("pfc-delay", "pose noise 0", {}, {"noise_xy_m": 0.0, "noise_theta_rad": 0.0}),
    ("pfc-delay", "10 % command loss", {}, {"cmd_loss": 0.1}),
    ("pfc-delay", "30 fps camera, 30 Hz control", {},
     {"camera_fps": 30.0, "control_period_s": 1 / 30}),
    ("kanayama", "default", {}, {}),
    ("kanayama", "slip 0", {}, {"slip": 0.0}),
    ("kanayama", "slip x sqrt(10)", {}, {"slip": 0.0949}),
]


def run_floor(base: Scenario, delays_s: tuple[float, ...] = (0.0, 0.15, 0.8, 1.0)) -> str:
    """Markdown table: the part of the tracking error no controller can remove.

    With a noise-free camera and the unfiltered delay-aware predictor (gain 1), the
    prediction Y_c(k+1) starts from the exact pose at t_capture and follows the commands
    actually sent with the exact model, so its error against the true pose at t + T is the
    wheel slip since t_capture alone, which nothing measured yet reveals. Its max over the run
    (mean / worst over seeds) is set against the max tracking error with the default noise."""
    out = ["| delay ms | unobservable slip drift, max cm (mean / worst) | pfc-delay max cm | "
           "kanayama max cm | pfc-delay / drift |", "|---:|---:|---:|---:|---:|"]
    clean = replace(base, controllers=("pfc-delay",), delays_s=delays_s, noise_xy_m=0.0,
                    noise_theta_rad=0.0)
    fl = {r["delay_ms"]: r for r in summarise(run_experiment(
        clean, ControlParams(correction_gain=1.0), keep_series=False))}
    real = replace(base, controllers=("pfc-delay", "kanayama"), delays_s=delays_s)
    tr = {(r["controller"], r["delay_ms"]): r for r in summarise(
        run_experiment(real, keep_series=False))}
    for d in delays_s:
        dm = round(d * 1000.0, 3)
        f, a, b = fl[dm], tr[("pfc-delay", dm)], tr[("kanayama", dm)]
        fm = f["prediction_max_error_m_mean"]
        out.append(
            f"| {dm:.0f} | {fm * 100:.2f} / {f['prediction_max_error_m_worst'] * 100:.2f} | "
            f"{a['max_error_m_mean'] * 100:.2f} | {b['max_error_m_mean'] * 100:.2f} | "
            f"{a['max_error_m_mean'] / fm:.2f} |"
        )
    return "\n".join(out)


def run_ablation(base: Scenario) -> str:
    """Markdown table: max error (cm, mean of seeds) at 150 and 800 ms, worst, rms and final
    heading error (degrees, mean of |.|) at 800 ms, runs that reached the goal. `base` gives
    seeds, seed and the unchanged parameters."""
    out = ["| controller | variant | max 150 | max 800 | worst 800 | rms 800 | final deg 800 | "
           "at goal |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, label, pk, sk in ROWS:
        sc = replace(base, controllers=(name,), delays_s=(0.15, 0.8), **sk)
        res = run_experiment(sc, ControlParams(**pk), keep_series=False)
        s = {r["delay_ms"]: r for r in summarise(res)}
        a, b = s[150.0], s[800.0]
        out.append(
            f"| {name} | {label} | {a['max_error_m_mean'] * 100:.2f} | "
            f"{b['max_error_m_mean'] * 100:.2f} | {b['max_error_m_worst'] * 100:.2f} | "
            f"{b['rms_error_m_mean'] * 100:.2f} | "
            f"{math.degrees(b['final_heading_error_rad_mean']):.2f} | "
            f"{a['reached'] + b['reached']}/"
            f"{a['runs'] + b['runs']} |"
        )
    return "\n".join(out) + "\n\n" + run_floor(base)


# Varied paths for the long-delay table of docs/control.md (`experiment --paths`):
# name -> (start, goal), each (x m, y m, heading deg)
PATHS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "paper": ((0.0, 0.0, 0.0), (2.0, 2.0, 90.0)),
    "straight": ((0.0, 1.0, 0.0), (2.0, 1.0, 0.0)),  # issue 12's first path
    "back-diagonal": ((1.5, 2.0, 180.0), (-0.5, 0.0, -90.0)),  # issue 12's second path
    "reverse": ((2.0, 1.0, 0.0), (0.0, 1.0, 0.0)),  # goal behind: turn, drive, turn
    "turn": ((1.0, 1.0, 0.0), (1.0, 1.0, 180.0)),  # on the spot
    "diagonal": ((0.0, 0.0, 45.0), (2.0, 2.0, 45.0)),
    "cross-diagonal": ((2.0, 0.0, 135.0), (0.0, 2.0, -45.0)),
    "short": ((0.0, 0.0, 0.0), (0.3, 0.2, 0.0)),
}


def path_scenario(base: Scenario, name: str) -> Scenario:
    (sx, sy, sd), (gx, gy, gd) = PATHS[name]
    return replace(base, start=(sx, sy, math.radians(sd)), goal=(gx, gy, math.radians(gd)))


def run_paths(base: Scenario, names: list[str] | None = None,
              controllers: tuple[str, str] = ("pfc-delay", "kanayama")) -> str:
    """Markdown table: every path x delay of `base` x its seeds, the two controllers side by
    side on common noise (max error mean / worst cm, their ratio, final cm, runs at goal)."""
    a, b = controllers
    out = [f"| path | delay ms | {a} max cm (mean / worst) | {b} max cm (mean / worst) | "
           f"{a} / {b} | final cm ({a} / {b}) | at goal ({a} / {b}) |",
           "|---|---:|---:|---:|---:|---:|---:|"]
    for name in names or list(PATHS):
        sc = replace(path_scenario(base, name), controllers=controllers)
        rows = {(r["controller"], r["delay_ms"]): r
                for r in summarise(run_experiment(sc, keep_series=False))}
        for d in sc.delays_s:
            dm = round(d * 1000.0, 3)
            x, y = rows[(a, dm)], rows[(b, dm)]
            out.append(
                f"| {name} | {dm:.0f} | {x['max_error_m_mean'] * 100:.2f} / "
                f"{x['max_error_m_worst'] * 100:.2f} | {y['max_error_m_mean'] * 100:.2f} / "
                f"{y['max_error_m_worst'] * 100:.2f} | "
                f"{x['max_error_m_mean'] / y['max_error_m_mean']:.2f} | "
                f"{x['final_error_m_mean'] * 100:.2f} / {y['final_error_m_mean'] * 100:.2f} | "
                f"{x['reached']}/{x['runs']} / {y['reached']}/{y['runs']} |"
            )
    return "\n".join(out)
