"""`soccer-host bench live`: the paper's scenario through every process of `up`.

One robot starts at (0, 0, 0 deg) in simbot; a goal (2, 2, 90 deg) is set over REST;
its frames are rendered by the virtual camera, detected by vision, controlled by
control, sent by radio over UDP, applied by simbot's firmware. Tracking error is the
distance between the reference position and the true position at the same time:
telemetry carries the reference Y_r(k+1) for `t + period` and `soccer/sim/truth` the
true pose, interpolated to that time. The offline experiment (`soccer-host
experiment`) is run with the same scenario for comparison.
"""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np


def tracking_errors(
    tel: np.ndarray, truth: np.ndarray, period_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tracking error series from telemetry and truth (pure).

    tel: (K, 3) rows (t, ref_x, ref_y), ref being the reference for t + period.
    truth: (M, 3) rows (t, x, y), sorted by t.
    Returns (times (K',), errors (K',) m) for the samples inside the truth's time span.
    """
    if len(tel) == 0 or len(truth) < 2:
        return np.zeros(0), np.zeros(0)
    t_ref = tel[:, 0] + period_s
    inside = (t_ref >= truth[0, 0]) & (t_ref <= truth[-1, 0])
    t_ref = t_ref[inside]
    x = np.interp(t_ref, truth[:, 0], truth[:, 1])
    y = np.interp(t_ref, truth[:, 0], truth[:, 2])
    err = np.hypot(tel[inside, 1] - x, tel[inside, 2] - y)
    return t_ref, err


def summarise(times: np.ndarray, err: np.ndarray) -> dict[str, Any]:
    if len(err) == 0:
        return {"max_error_m": None, "rms_error_m": None, "final_error_m": None, "samples": 0}
    return {
        "max_error_m": float(err.max()),
        "rms_error_m": float(np.sqrt(np.mean(err**2))),
        "final_error_m": float(err[-1]),
        "samples": int(len(err)),
        "duration_s": float(times[-1] - times[0]),
    }


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def live(
    delay_ms: float,
    controller: str = "pfc-delay",
    timeout_s: float = 40.0,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    goal: tuple[float, float, float] = (2.0, 2.0, 90.0),
    simbot_args: tuple[str, ...] = (),
    out: Any = None,
    settle_s: float = 3.0,
    goal_tol_m: float = 0.004,
    radio_tick_ms: float | None = None,
) -> dict[str, Any]:
    """One live run through up's process set; the robot's tracking error summary."""
    import httpx
    import zenoh

    from host import bus, up
    from host.bus import keys
    from host.messages import Pose, Telemetry, Truth, decode

    port, zport, rport = _free_port(), _free_port(), _free_udp_port()
    ep = f"tcp/127.0.0.1:{zport}"
    data = tempfile.mkdtemp(prefix="soccer-live-")
    opts = up.UpOptions(
        robots=1, delay_ms=delay_ms, port=port, listen=ep, radio_port=rport, data_dir=data,
        extra={
            "simbot": ["--start", f"{start[0]},{start[1]},{start[2]}", "--ball", "",
                       *simbot_args],
            "control": ["--controller", controller],
        },
        # the offline run keeps controlling while it settles; control would stop at its
        # 3 cm holding tolerance, so tighten that to keep the comparison fair
        env={
            "control": {"SOCCER_GOAL_TOL_M": f"{goal_tol_m:g}"},
            **({"radio": {"SOCCER_TICK_MS": f"{radio_tick_ms:g}"}} if radio_tick_ms else {}),
        },
    )
    runner = up.Up(up.plan(opts), connect=ep, out=out or io.StringIO(), log_dir=Path(data))
    lock = threading.Lock()
    tel: list[tuple[float, float, float]] = []
    phase: list[bool] = []  # True while tracking (the reference moves), False holding
    delays: list[float] = []
    poses: list[tuple[float, float, float]] = []  # (t_capture, x, y) from vision
    truth: list[tuple[float, float, float]] = []
    states: list[str] = []
    result: dict[str, Any] = {"controller": controller, "delay_ms": delay_ms, "mode": "live"}

    def states_ok() -> bool:  # from the first tracking sample on (the goal's reference)
        return "tracking" in states

    def on_tel(s: zenoh.Sample) -> None:
        m = decode(Telemetry, s.payload.to_bytes())
        with lock:
            states.append(m.state)
            if m.delay is not None and m.state == "tracking":
                delays.append(m.delay)
            if m.state in ("tracking", "holding") and m.reference is not None and states_ok():
                tel.append((m.t, m.reference.x, m.reference.y))
                phase.append(m.state == "tracking")

    def on_pose(s: zenoh.Sample) -> None:
        m = decode(Pose, s.payload.to_bytes())
        with lock:
            poses.append((m.t_capture, m.x, m.y))

    def on_truth(s: zenoh.Sample) -> None:
        m = decode(Truth, s.payload.to_bytes())
        for r in m.robots:
            if r.robot_id == 0:
                with lock:
                    truth.append((m.t, r.x, r.y))

    try:
        runner.start()
        session = bus.open_session([ep])
        subs = [
            session.declare_subscriber(keys.telemetry(0), on_tel),
            session.declare_subscriber(keys.TRUTH, on_truth),
            session.declare_subscriber(keys.pose(0), on_pose),
        ]
        t_set = time.monotonic()
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            r = http.put("/api/robots/0/goal", json={
                "x": goal[0], "y": goal[1], "theta": math.radians(goal[2]),
                "controller": controller,
            })
            r.raise_for_status()
        done = False
        while time.monotonic() - t_set < timeout_s:
            with lock:
                done = bool(tel) and states[-1] == "holding"
            if done:
                break
            time.sleep(0.05)
        result["reached"] = done
        result["time_to_holding_s"] = time.monotonic() - t_set if done else None
        if done:  # the offline experiment also keeps measuring while the robot settles
            time.sleep(settle_s)
        bus.close_quietly(subs)
        session.close()
    except up.StartError as exc:
        result["error"] = str(exc)
        return result
    finally:
        runner.shutdown()
    with lock:
        tel_a = np.array(tel, float).reshape(-1, 3)
        truth_a = np.array(sorted(truth), float).reshape(-1, 3)
    period = float(np.median(np.diff(tel_a[:, 0]))) if len(tel_a) > 2 else 1 / 60
    times, err = tracking_errors(tel_a, truth_a, period)
    result.update(summarise(times, err))
    trk = np.array(phase, bool)
    if len(truth_a) >= 2 and len(tel_a):
        inside = (tel_a[:, 0] + period >= truth_a[0, 0]) & (tel_a[:, 0] + period <= truth_a[-1, 0])
        moving = trk[inside]
        if moving.any():
            result["tracking_phase_max_error_m"] = float(err[moving].max())
            result["tracking_phase_rms_error_m"] = float(np.sqrt(np.mean(err[moving] ** 2)))
    result["period_s"] = period
    with lock:
        pose_a = np.array(poses, float).reshape(-1, 3)
        result["states"] = {k: states.count(k) for k in sorted(set(states))}
        result["delay_mean_s"] = float(np.mean(delays)) if delays else None
    # vision's own error: its pose against the truth at the frame's t_capture
    _, verr = tracking_errors(pose_a, truth_a, 0.0)
    if len(verr):
        result["vision_error_p50_m"] = float(np.percentile(verr, 50))
        result["vision_error_p95_m"] = float(np.percentile(verr, 95))
    t0 = float(times[0]) if len(times) else 0.0
    result["series"] = {"t": [round(float(t) - t0, 4) for t in times],
                        "error_m": [round(float(e), 5) for e in err]}
    return result


def offline(delays_ms: list[float], controller: str) -> dict[float, dict[str, Any]]:
    """The offline experiment's numbers for the same scenario, mean over its seeds.

    Uses `soccer-host experiment --json` (the documented contract); falls back to
    `host.control.experiment` in-process where that command is not there.
    """
    rows: list[dict[str, Any]]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "offline.json"
        cmd = [
            sys.executable, "-m", "host.cli", "experiment", "--controllers", controller,
            "--delays-ms", ",".join(f"{x:g}" for x in delays_ms), "--json", str(path),
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode == 0 and path.exists():
            rows = json.loads(path.read_text())["results"]
        elif "No such command" in r.stderr:
            from host.control.experiment import Scenario, run_experiment

            sc = Scenario(controllers=(controller,), delays_s=tuple(x / 1e3 for x in delays_ms))
            rows = run_experiment(sc, keep_series=False)
        else:
            raise RuntimeError(f"offline experiment failed: {r.stderr[-2000:]}")
    out: dict[float, dict[str, Any]] = {}
    for d_ms in delays_ms:
        mine = [x for x in rows if x["controller"] == controller
                and abs(float(x["delay_ms"]) - d_ms) < 1e-6]
        if mine:
            out[float(d_ms)] = {
                k: float(np.mean([x[k] for x in mine]))
                for k in ("max_error_m", "rms_error_m", "final_error_m")
            } | {"runs": len(mine)}
    return out


def main(
    delays_ms: list[float],
    controller: str = "pfc-delay",
    timeout_s: float = 40.0,
    offline_too: bool = True,
    simbot_args: tuple[str, ...] = (),
    verbose: bool = False,
    radio_tick_ms: float | None = None,
    repeats: int = 1,
) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    ref: dict[float, dict[str, Any]] = {}
    if offline_too:
        try:
            ref = offline(delays_ms, controller)
        except (RuntimeError, KeyError, ValueError, subprocess.TimeoutExpired) as exc:
            print(f"offline experiment unavailable: {exc}", file=sys.stderr)
    for d in delays_ms:
        runs = [
            live(d, controller, timeout_s, simbot_args=simbot_args,
                 out=sys.stderr if verbose else None, radio_tick_ms=radio_tick_ms)
            for _ in range(max(1, repeats))
        ]
        row = dict(runs[0])
        ok = [r for r in runs if r.get("max_error_m") is not None]
        if len(runs) > 1 and ok:  # mean over repeated live runs, like the offline seeds
            for k in ("max_error_m", "rms_error_m", "final_error_m"):
                row[k] = float(np.mean([r[k] for r in ok]))
            row["runs"] = len(ok)
            row["reached"] = all(r.get("reached") for r in runs)
            row.pop("series", None)
        off = ref.get(float(d))
        if off is not None:
            row["offline_max_error_m"] = off.get("max_error_m")
            row["offline_rms_error_m"] = off.get("rms_error_m")
            if row.get("rms_error_m") is not None and off.get("rms_error_m"):
                row["ratio_rms"] = row["rms_error_m"] / off["rms_error_m"]
            if row.get("max_error_m") is not None and off.get("max_error_m"):
                row["ratio_max"] = row["max_error_m"] / off["max_error_m"]
        rows.append(row)
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    def cm(v: Any) -> str:
        return "   -  " if v is None else f"{100 * v:6.2f}"

    def ratio(v: Any) -> str:
        return "  -  " if v is None else f"{v:5.2f}"

    lines = [
        "controller  delay  | live max  rms   final (cm) | offline max  rms (cm) | ratio max  rms",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(f"{r['controller']:<10} {r['delay_ms']:5.0f}  | ERROR: {r['error']}")
            continue
        lines.append(
            f"{r['controller']:<10} {r['delay_ms']:5.0f}  | {cm(r.get('max_error_m'))} "
            f"{cm(r.get('rms_error_m'))} {cm(r.get('final_error_m'))}    | "
            f"{cm(r.get('offline_max_error_m'))}  {cm(r.get('offline_rms_error_m'))}    | "
            f"{ratio(r.get('ratio_max'))}   {ratio(r.get('ratio_rms'))}"
            + ("" if r.get("reached") else "   (did not reach holding)")
        )
    return "\n".join(lines)
