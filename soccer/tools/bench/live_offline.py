"""The offline side of `soccer-host bench live` (soccer/tools/bench/live.py): the offline
experiment's numbers for the same scenario, run as `soccer-host experiment --json`, and the
live / offline ratios."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def phase_summary(err: np.ndarray) -> dict[str, Any]:
    """Max and RMS while the reference moves (the paper's Fig. 5 window)."""
    if len(err) == 0:
        return {"tracking_max_error_m": None, "tracking_rms_error_m": None}
    return {
        "tracking_max_error_m": float(err.max()),
        "tracking_rms_error_m": float(np.sqrt(np.mean(err**2))),
    }


def offline(
    delays_ms: list[float], controller: str, settle_s: float = 3.0, seeds: int = 30,
    noise: tuple[float, float] | None = None,
) -> dict[float, dict[str, Any]]:
    """The offline experiment's numbers for the same scenario, mean over its seeds
    (30 by default: with 10 the mean max error moves by about 20% with the noise draw).
    noise: (xy std m, heading std rad) of the simulated camera; None: the experiment's
    default (2 mm, 0.01 rad).

    Uses `soccer-host experiment --json` (the documented contract); falls back to
    `soccer.tools.experiment` in-process where that command is not there.
    """
    rows: list[dict[str, Any]]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "offline.json"
        cmd = [
            sys.executable, "-m", "soccer.tools.cli", "experiment", "--controllers", controller,
            "--delays-ms", ",".join(f"{x:g}" for x in delays_ms), "--seeds", str(seeds),
            "--json", str(path),
        ]
        if noise is not None:
            cmd += ["--noise-mm", f"{noise[0] * 1e3:.4g}", "--noise-deg",
                    f"{np.degrees(noise[1]):.4g}"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode == 0 and path.exists():
            rows = json.loads(path.read_text())["results"]
        elif "No such command" in r.stderr:
            from soccer.tools.experiment import Scenario, run_experiment

            sc = Scenario(controllers=(controller,), delays_s=tuple(x / 1e3 for x in delays_ms),
                          seeds=seeds)
            rows = run_experiment(sc, keep_series=True)
        else:
            raise RuntimeError(f"offline experiment failed: {r.stderr[-2000:]}")
    out: dict[float, dict[str, Any]] = {}
    for d_ms in delays_ms:
        mine = [x for x in rows if x["controller"] == controller
                and abs(float(x["delay_ms"]) - d_ms) < 1e-6]
        if not mine:
            continue
        row: dict[str, Any] = {
            k: float(np.mean([x[k] for x in mine]))
            for k in ("max_error_m", "rms_error_m", "final_error_m")
        }
        phases = []
        for x in mine:  # while the reference moves (it ends at reference_end_s)
            ser = x.get("series")
            if ser:
                t, e = np.asarray(ser["t"], float), np.asarray(ser["error_m"], float)
                t_end = x.get("reference_end_s", t[-1] - settle_s)
                period = float(t[1] - t[0]) if len(t) > 1 else 0.0  # as live: end + period
                phases.append(phase_summary(e[t <= t_end + period + 1e-9]))
        if phases:
            for k in ("tracking_max_error_m", "tracking_rms_error_m"):
                row[k] = float(np.mean([p[k] for p in phases]))
            row["tracking_rms_sd_m"] = float(np.std([p["tracking_rms_error_m"] for p in phases]))
        row["runs"] = len(mine)
        out[float(d_ms)] = row
    return out


def _measured_noise(rows: list[dict[str, Any]]) -> tuple[float, float] | None:
    """Mean (xy std m, heading std rad) of vision against truth over every live run."""
    xy = [r["vision_xy_std_m"] for row in rows for r in row["per_run"]
          if r.get("vision_xy_std_m") is not None]
    th = [r["vision_theta_std_rad"] for row in rows for r in row["per_run"]
          if r.get("vision_theta_std_rad") is not None]
    return (float(np.mean(xy)), float(np.mean(th))) if xy and th else None


def compare_offline(rows: list[dict[str, Any]], delays_ms: list[float], controller: str,
                    metrics: tuple[str, ...]) -> None:
    """Add the offline experiment's numbers and the live / offline ratios to each live row:
    at the noise vision was measured to have (`offline_*`, `ratio_*`) and at the
    experiment's default noise (`default_offline_*`, `default_ratio_*`)."""
    noise = _measured_noise(rows)
    # (camera noise, the row prefixes its numbers go to): the measured noise is the
    # comparison; without vision statistics the default-noise run is both
    plans: list[tuple[tuple[float, float] | None, tuple[str, ...]]] = (
        [(noise, ("",)), (None, ("default_",))] if noise is not None
        else [(None, ("", "default_"))])
    for nz, prefixes in plans:
        try:
            ref = offline(delays_ms, controller, noise=nz)
        except (RuntimeError, KeyError, ValueError, subprocess.TimeoutExpired) as exc:
            print(f"offline experiment unavailable: {exc}", file=sys.stderr)
            continue
        for row in rows:
            off = ref.get(float(row["delay_ms"]))
            if off is None:
                continue
            for prefix in prefixes:
                for k in metrics:
                    row[f"{prefix}offline_{k}"] = off.get(k)
                    if row.get(k) is not None and off.get(k):
                        row[f"{prefix}ratio_{k}"] = row[k] / off[k]
                row[f"{prefix}offline_runs"] = off.get("runs")
                row[f"{prefix}offline_tracking_rms_sd_m"] = off.get("tracking_rms_sd_m")
            if nz is not None:
                row["offline_noise_xy_m"], row["offline_noise_theta_rad"] = nz
