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
import math
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from soccer.kernel.kinematics import wrap_angle
from soccer.tools.bench.live_offline import compare_offline, phase_summary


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


def tracking_bias(
    tel: np.ndarray, truth: np.ndarray, period_s: float, t_until: float | None = None,
) -> dict[str, float]:
    """The tracking error split along / across the robot's true heading (pure): mean and
    std of (reference - truth) at each reference's time, m. A mean along the heading is a
    timing error (the robot behind or ahead of its reference: an unmodelled delay between
    the command and the wheels shows here), across it a turning error.

    tel: (K, 3) rows (t, ref_x, ref_y), ref for t + period; truth: (M, 4) rows
    (t, x, y, theta), sorted by t; t_until: only references up to this time (s)."""
    if len(tel) == 0 or len(truth) < 2:
        return {}
    t = tel[:, 0] + period_s
    inside = (t >= truth[0, 0]) & (t <= truth[-1, 0])
    if t_until is not None:
        inside &= t <= t_until
    if not inside.any():
        return {}
    t, r = t[inside], tel[inside]
    ex = r[:, 1] - np.interp(t, truth[:, 0], truth[:, 1])
    ey = r[:, 2] - np.interp(t, truth[:, 0], truth[:, 2])
    th = np.interp(t, truth[:, 0], np.unwrap(truth[:, 3]))
    along = ex * np.cos(th) + ey * np.sin(th)
    across = -ex * np.sin(th) + ey * np.cos(th)
    return {
        "tracking_along_mean_m": float(along.mean()),
        "tracking_along_std_m": float(along.std()),
        "tracking_across_mean_m": float(across.mean()),
        "tracking_across_std_m": float(across.std()),
    }


def vision_noise(poses: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Vision's own error against the truth at each pose's `t_capture` (pure).

    poses: (K, 4) rows (t_capture, x, y, theta); truth: (M, 4) rows (t, x, y, theta),
    sorted by t. Returns the radial position error's p50/p95 (m), the per-axis position
    std (m) and the heading error's mean and std (rad): the noise figures to give the
    offline experiment for "the same settings".
    """
    if len(poses) == 0 or len(truth) < 2:
        return {}
    inside = (poses[:, 0] >= truth[0, 0]) & (poses[:, 0] <= truth[-1, 0])
    p = poses[inside]
    if len(p) == 0:
        return {}
    dx = p[:, 1] - np.interp(p[:, 0], truth[:, 0], truth[:, 1])
    dy = p[:, 2] - np.interp(p[:, 0], truth[:, 0], truth[:, 2])
    th = np.interp(p[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    dth = wrap_angle(p[:, 3] - th)
    r = np.hypot(dx, dy)

    def autocorr(e: np.ndarray, lag: int) -> float:
        e = e - e.mean()
        den = float(np.dot(e, e))
        return float(np.dot(e[:-lag], e[lag:]) / den) if len(e) > lag and den > 0 else 0.0

    return {
        # frame-to-frame correlation: white noise is averaged by the predictor's filter,
        # correlated noise is not (and a heading error grows with the delay's distance)
        "vision_theta_autocorr_lag1": autocorr(dth, 1),
        "vision_theta_autocorr_lag10": autocorr(dth, 10),
        "vision_xy_autocorr_lag1": (autocorr(dx, 1) + autocorr(dy, 1)) / 2,
        "vision_xy_autocorr_lag10": (autocorr(dx, 10) + autocorr(dy, 10)) / 2,
        # a bias is not averaged away by any filter: the loop tracks the biased pose
        "vision_bias_x_m": float(dx.mean()),
        "vision_bias_y_m": float(dy.mean()),
        "vision_bias_forward_m": float(np.mean(dx * np.cos(th) + dy * np.sin(th))),
        "vision_bias_left_m": float(np.mean(-dx * np.sin(th) + dy * np.cos(th))),
        "vision_error_p50_m": float(np.percentile(r, 50)),
        "vision_error_p95_m": float(np.percentile(r, 95)),
        "vision_xy_std_m": float(np.sqrt(np.mean(dx**2 + dy**2) / 2)),
        "vision_theta_mean_rad": float(np.mean(dth)),
        "vision_theta_std_rad": float(np.std(dth)),
    }


def prediction_error(comp: np.ndarray, truth: np.ndarray, period_s: float) -> dict[str, float]:
    """How far control's predicted pose Y_c(k+1) (for t + T) is from the truth then (pure).

    comp: (K, 3) rows (t, x, y); truth: (M, 4) rows (t, x, y, theta). Besides the size
    (p50, max), the mean error split along / across the robot's true heading: a bias
    along it means the model's timing or speed is off, across it its turning.
    """
    if len(comp) == 0 or len(truth) < 2:
        return {}
    t = comp[:, 0] + period_s
    inside = (t >= truth[0, 0]) & (t <= truth[-1, 0])
    if not inside.any():
        return {}
    t, c = t[inside], comp[inside]
    x = np.interp(t, truth[:, 0], truth[:, 1])
    y = np.interp(t, truth[:, 0], truth[:, 2])
    th = np.interp(t, truth[:, 0], np.unwrap(truth[:, 3]))
    ex, ey = c[:, 1] - x, c[:, 2] - y
    along = ex * np.cos(th) + ey * np.sin(th)
    across = -ex * np.sin(th) + ey * np.cos(th)
    r = np.hypot(ex, ey)
    return {
        "prediction_error_p50_m": float(np.percentile(r, 50)),
        "prediction_error_max_m": float(r.max()),
        "prediction_bias_along_m": float(along.mean()),
        "prediction_bias_across_m": float(across.mean()),
        "prediction_along_std_m": float(along.std()),
        "prediction_across_std_m": float(across.std()),
    }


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




def live(
    delay_ms: float,
    controller: str = "pfc-delay",
    timeout_s: float = 40.0,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    goal: tuple[float, float, float] = (2.0, 2.0, 90.0),
    simbot_args: tuple[str, ...] = (),
    out: Any = None,
    settle_s: float = 3.0,
    goal_tol_m: float = 0.01,
    radio_tick_ms: float | None = None,
    control_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    """One live run through up's process set; the robot's tracking error summary."""
    import httpx
    import zenoh

    from soccer.fabric import bus
    from soccer.fabric.bus import keys
    from soccer.kernel.messages import Pose, Telemetry, Truth, decode
    from soccer.tools import up, up_plan

    port, zport, rport = bus.free_port(), bus.free_port(), bus.free_port(socket.SOCK_DGRAM)
    ep = f"tcp/127.0.0.1:{zport}"
    data = tempfile.mkdtemp(prefix="soccer-live-")
    opts = up_plan.UpOptions(
        robots=1, delay_ms=delay_ms, port=port, listen=ep, radio_port=rport, data_dir=data,
        extra={
            "simbot": ["--start", f"{start[0]},{start[1]},{start[2]}", "--ball", "",
                       *simbot_args],
            "control": ["--controller", controller, *control_args],
        },
        # the offline run keeps controlling while it settles; control would stop at its
        # 3 cm holding tolerance, so tighten that (settle phase only; see tracking_*)
        settings={
            "control": {"goal_tol_m": goal_tol_m},
            **({"radio": {"tick_ms": radio_tick_ms}} if radio_tick_ms else {}),
        },
    )
    runner = up.Up(up_plan.plan(opts), connect=ep, out=out or io.StringIO(), log_dir=Path(data))
    lock = threading.Lock()
    tel: list[tuple[float, float, float]] = []
    ref_end: list[float | None] = [None]  # wall time the reference reached the goal
    delays: list[float] = []
    comp: list[tuple[float, float, float]] = []  # (t, Y_c(k+1) x, y): the prediction for t+T
    poses: list[tuple[float, float, float, float]] = []  # (t_capture, x, y, theta), vision
    truth: list[tuple[float, float, float, float]] = []  # (t, x, y, theta)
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
                if m.compensated is not None and m.state == "tracking":
                    comp.append((m.t, m.compensated.x, m.compensated.y))
                at_goal = math.hypot(m.reference.x - goal[0], m.reference.y - goal[1]) < 1e-6
                if at_goal and ref_end[0] is None:
                    ref_end[0] = m.t  # the reference has arrived; the robot settles now

    def on_pose(s: zenoh.Sample) -> None:
        m = decode(Pose, s.payload.to_bytes())
        with lock:
            poses.append((m.t_capture, m.x, m.y, m.theta))

    def on_truth(s: zenoh.Sample) -> None:
        m = decode(Truth, s.payload.to_bytes())
        for r in m.robots:
            if r.robot_id == 0:
                with lock:
                    truth.append((m.t, r.x, r.y, r.theta))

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
        # like the offline experiment: measure until settle_s after the reference ended
        while time.monotonic() - t_set < timeout_s:
            with lock:
                end = ref_end[0]
            if end is not None and time.time() >= end + settle_s:
                break
            time.sleep(0.05)
        with lock:
            result["reached"] = "holding" in states
            if ref_end[0] is not None and tel:
                result["reference_s"] = ref_end[0] - tel[0][0]
        bus.close_quietly(subs)
        session.close()
    except up.StartError as exc:
        result["error"] = str(exc)
        return result
    finally:
        runner.shutdown()
    with lock:
        tel_a = np.array(tel, float).reshape(-1, 3)
        truth_a = np.array(sorted(truth), float).reshape(-1, 4)
    period = float(np.median(np.diff(tel_a[:, 0]))) if len(tel_a) > 2 else 1 / 60
    times, err = tracking_errors(tel_a, truth_a[:, :3], period)
    end = ref_end[0]
    if end is not None:  # the same window as offline: until settle_s after the reference
        keep = times <= end + settle_s
        times, err = times[keep], err[keep]
    result.update(summarise(times, err))
    if end is not None and len(times):
        moving = times <= end + period
        result.update(phase_summary(err[moving]))
        result.update(tracking_bias(tel_a, truth_a, period, t_until=end + period))
    result["period_s"] = period
    with lock:
        pose_a = np.array(poses, float).reshape(-1, 4)
        result["states"] = {k: states.count(k) for k in sorted(set(states))}
        result["delay_mean_s"] = float(np.mean(delays)) if delays else None
    # vision's own error: its pose against the truth at the frame's t_capture
    result.update(vision_noise(pose_a, truth_a))
    with lock:
        comp_a = np.array(comp, float).reshape(-1, 3)
    result.update(prediction_error(comp_a, truth_a, period))
    t0 = float(times[0]) if len(times) else 0.0
    result["series"] = {"t": [round(float(t) - t0, 4) for t in times],
                        "error_m": [round(float(e), 5) for e in err]}
    return result


METRICS = ("tracking_max_error_m", "tracking_rms_error_m", "max_error_m", "rms_error_m",
           "final_error_m")


def main(
    delays_ms: list[float],
    controller: str = "pfc-delay",
    timeout_s: float = 40.0,
    offline_too: bool = True,
    simbot_args: tuple[str, ...] = (),
    verbose: bool = False,
    radio_tick_ms: float | None = None,
    repeats: int = 3,
    control_args: tuple[str, ...] = (),
) -> list[dict[str, Any]]:
    """Live runs (mean over `repeats`) beside the offline experiment's mean over seeds.

    The offline runs simulate the camera with the noise vision was measured to have in these
    live runs (per-axis xy std and heading std against truth, mean over the runs): the same
    sensor, so that the ratio compares the control loops, not two noise levels. The
    experiment's default noise (2 mm, 0.01 rad) is kept beside it (`default_offline_*`,
    `default_ratio_*`)."""
    rows: list[dict[str, Any]] = []
    for d in delays_ms:
        runs = [
            live(d, controller, timeout_s, simbot_args=simbot_args,
                 out=sys.stderr if verbose else None, radio_tick_ms=radio_tick_ms,
                 control_args=control_args)
            for _ in range(max(1, repeats))
        ]
        row: dict[str, Any] = {"controller": controller, "delay_ms": d, "mode": "live"}
        ok = [r for r in runs if r.get("tracking_max_error_m") is not None]
        errors = [r["error"] for r in runs if r.get("error")]
        if errors:
            row["error"] = errors[0]
        for k in METRICS:
            vals = [r[k] for r in ok if r.get(k) is not None]
            row[k] = float(np.mean(vals)) if vals else None
        row["runs"] = len(ok)
        row["per_run"] = [{k: v for k, v in r.items() if k != "series"} for r in runs]
        if len(runs) == 1:
            row["series"] = runs[0].get("series")
        rows.append(row)
    if offline_too:
        compare_offline(rows, delays_ms, controller, METRICS)
    return rows


def _span(row: dict[str, Any]) -> str:
    vals = [r["tracking_rms_error_m"] for r in row.get("per_run", [])
            if r.get("tracking_rms_error_m") is not None]
    return f"{100 * min(vals):.2f}-{100 * max(vals):.2f}" if vals else "-"


def table(rows: list[dict[str, Any]]) -> str:
    """While the reference moves (the paper's window), then the whole run incl. settling."""

    def cm(v: Any) -> str:
        return "    - " if v is None else f"{100 * v:6.2f}"

    def x(v: Any) -> str:
        return "    - " if v is None else f" {v:5.2f}"

    lines = [
        "                  | while the reference moves (cm)  ratio | whole run + 3 s settle (cm)",
        "controller  delay | live max  rms|offl max  rms| max  rms| live max  rms|offl max  rms",
    ]
    for r in rows:
        if r.get("error") and not r.get("runs"):
            lines.append(f"{r['controller']:<10} {r['delay_ms']:5.0f}  | ERROR: {r['error']}")
            continue
        g = r.get
        lines.append(
            f"{r['controller']:<10} {r['delay_ms']:5.0f} |"
            f"{cm(g('tracking_max_error_m'))}{cm(g('tracking_rms_error_m'))} |"
            f"{cm(g('offline_tracking_max_error_m'))}{cm(g('offline_tracking_rms_error_m'))} |"
            f"{x(g('ratio_tracking_max_error_m'))}{x(g('ratio_tracking_rms_error_m'))} |"
            f"{cm(g('max_error_m'))}{cm(g('rms_error_m'))} |"
            f"{cm(g('offline_max_error_m'))}{cm(g('offline_rms_error_m'))}"
            f"   ({g('runs')} live, {g('offline_runs') or 0} offline runs)"
        )
    spread = [
        f"{r['delay_ms']:.0f} ms live {_span(r)}, offline sd "
        + ("-" if r.get("offline_tracking_rms_sd_m") is None
           else f"{100 * r['offline_tracking_rms_sd_m']:.2f}")
        for r in rows if r.get("runs")
    ]
    if spread:
        lines.append("spread of the RMS while the reference moves, cm (live runs min-max; "
                     "offline sd over seeds): " + "; ".join(spread))
    nz = next((r for r in rows if r.get("offline_noise_xy_m") is not None), None)
    if nz is not None:
        lines.append(
            f"offline camera noise as vision measured it here: "
            f"{nz['offline_noise_xy_m'] * 1e3:.2f} mm, "
            f"{np.degrees(nz['offline_noise_theta_rad']):.2f} deg; at the experiment's "
            "default (2 mm, 0.57 deg) the ratios max / rms are "
            + ", ".join(f"{r['delay_ms']:.0f} ms {x(r.get('default_ratio_tracking_max_error_m'))}"
                        f" /{x(r.get('default_ratio_tracking_rms_error_m'))}" for r in rows))
    return "\n".join(lines)
