"""The paper's experiment, offline: pure simulation of controllers x delays x seeds.

Every run of one call is simulated side by side (one vectorised plant for all runs, one
vectorised controller per controller name), so the default experiment takes seconds.
Time is simulated: nothing here reads a clock.

Tracking error (the headline number) = distance between the reference position at time t
and the robot's true position at time t. The paper plots a "measured" variant (reference
vs measured position); we report it too: distance between the measured position and the
reference at the measurement's capture time.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soccer.control.controllers import CONTROLLER_NAMES, ControlParams, make_controller
from soccer.control.reference import plan_reference
from soccer.kernel.kinematics import wrap_angle
from soccer.kernel.robot import RobotParams, initial_state, plant_step
from soccer.simbot.sensor import SensorModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y (m), theta (rad)
    goal: tuple[float, float, float] = (2.0, 2.0, math.pi / 2)
    controllers: tuple[str, ...] = CONTROLLER_NAMES
    delays_s: tuple[float, ...] = (0.15, 0.8)
    seed: int = 0
    seeds: int = 10
    noise_xy_m: float = 0.002
    noise_theta_rad: float = 0.01
    slip: float = 0.03
    cmd_loss: float = 0.0
    actuation_delay_s: float = 0.0  # a command reaches the wheels this long after issue (< T)
    actuation_known: bool = True  # the controllers are configured with that delay
    control_period_s: float = 1.0 / 60.0
    camera_fps: float = 60.0
    plant_hz: float = 500.0
    ref_max_speed: float = 0.8  # m/s
    ref_max_accel: float = 1.0  # m/s^2
    settle_s: float = 3.0  # simulated time after the reference has reached the goal
    goal_tol_m: float = 0.02
    goal_tol_rad: float = math.radians(5.0)
    robot: RobotParams = field(default_factory=RobotParams)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["start_deg"] = math.degrees(self.start[2])
        d["goal_deg"] = math.degrees(self.goal[2])
        return d


def run_experiment(
    sc: Scenario, params: ControlParams | None = None, *, keep_series: bool = True
) -> list[dict[str, Any]]:
    """Simulate every (controller, delay, seed) and return one result dict per run."""
    robot = replace(sc.robot, slip=sc.slip)
    base = params or ControlParams()
    hist = max(base.history_s, max(sc.delays_s) + 0.25)
    cp = replace(base, period_s=sc.control_period_s, robot=robot, history_s=hist)
    if params is None and sc.actuation_known:
        cp = replace(cp, actuation_delay_s=sc.actuation_delay_s)
    names, D, S = list(sc.controllers), len(sc.delays_s), int(sc.seeds)
    n_c = D * S
    N = len(names) * n_c
    delay_rows = np.tile(np.repeat(np.asarray(sc.delays_s, float), S), len(names))
    start = np.asarray(sc.start, float)
    goal = np.asarray(sc.goal, float)
    traj = plan_reference(
        start, goal, 0.0, sc.ref_max_speed, sc.ref_max_accel,
        wheel_rim_speed=robot.max_speed, wheel_base=robot.wheel_base,
    )
    T = sc.control_period_s
    K = int(math.ceil((traj.t_end + sc.settle_s) / T)) + 1
    times = np.arange(K) * T
    ref_now, _ = traj.sample_array(times)
    ref_next, ref_vel = traj.sample_array(times + T)
    ctls = [make_controller(nm, n_c, cp) for nm in names]
    rng = np.random.default_rng(sc.seed)
    sensor = SensorModel(
        sc.camera_fps, delay_rows, sc.noise_xy_m, sc.noise_theta_rad,
        np.random.default_rng(sc.seed + 7919),
        capacity=int((max(sc.delays_s) + 0.5) * max(sc.plant_hz, sc.camera_fps)) + 16,
    )
    plant = initial_state(np.tile(start, (N, 1)))
    sub = max(1, int(round(T * sc.plant_hz)))
    dt = T / sub
    applied = np.zeros((N, 2))
    held = applied  # what the wheels run on until the newest command arrives
    if not 0.0 <= sc.actuation_delay_s < T:
        raise ValueError(f"actuation delay must be in [0, T), got {sc.actuation_delay_s}")
    err = np.empty((K, N))
    meas_err = np.empty((K, N))
    head_err = np.empty((K, N))
    goal_pos_err = np.empty((K, N))
    pred_err = np.empty((K, N))  # |true position at t + T - Y_c(k+1)|: the estimate's error
    yc = np.empty((N, 3))
    goal_rows = np.tile(goal, (n_c, 1))
    for k, t in enumerate(times):
        sensor.record(t, plant.pose)
        meas, tcap, _ = sensor.read(t)
        err[k] = np.hypot(*(ref_now[k, :2] - plant.pose[:, :2]).T)
        ref_cap, _ = traj.sample_array(tcap)
        meas_err[k] = np.hypot(*(ref_cap[:, :2] - meas[:, :2]).T)
        goal_pos_err[k] = np.hypot(*(goal[:2] - plant.pose[:, :2]).T)
        head_err[k] = wrap_angle(goal[2] - plant.pose[:, 2])
        cmd = np.empty((N, 2))
        rn = np.broadcast_to(ref_next[k], (n_c, 3))
        rv = np.broadcast_to(ref_vel[k], (n_c, 2))
        for ci, ctl in enumerate(ctls):
            rows = slice(ci * n_c, (ci + 1) * n_c)
            out = ctl.step(float(t), meas[rows], tcap[rows], rn, rv, goal_rows)
            cmd[rows, 0] = out.omega_left
            cmd[rows, 1] = out.omega_right
            yc[rows] = out.compensated
        if sc.cmd_loss > 0:
            lost = rng.random(N) < sc.cmd_loss
            applied = np.where(lost[:, None], applied, cmd)  # robot keeps the last command
        else:
            applied = cmd
        for j in range(sub):
            # the radio hop: the previous command drives the wheels until this one arrives
            wheels = held if j * dt < sc.actuation_delay_s - 1e-12 else applied
            plant = plant_step(plant, wheels, dt, robot, rng)
            if j < sub - 1:
                sensor.record(t + (j + 1) * dt, plant.pose)
        pred_err[k] = np.hypot(*(plant.pose[:, :2] - yc[:, :2]).T)
        held = applied
    results = []
    at_goal = (goal_pos_err <= sc.goal_tol_m) & (np.abs(head_err) <= sc.goal_tol_rad)
    for ci, nm in enumerate(names):
        for di, d in enumerate(sc.delays_s):
            for si in range(S):
                r = ci * n_c + di * S + si
                ok = at_goal[:, r]
                if ok[-1]:
                    bad = np.nonzero(~ok)[0]
                    ttg: float | None = float(times[bad[-1] + 1]) if bad.size else 0.0
                else:
                    ttg = None
                res: dict[str, Any] = {
                    "controller": nm,
                    "delay_ms": round(d * 1000.0, 3),
                    "seed": sc.seed + si,
                    "max_error_m": float(err[:, r].max()),
                    "rms_error_m": float(np.sqrt(np.mean(err[:, r] ** 2))),
                    "final_error_m": float(goal_pos_err[-1, r]),
                    "final_heading_error_rad": float(head_err[-1, r]),
                    "time_to_goal_s": ttg,
                    "measured_max_error_m": float(meas_err[:, r].max()),
                    "measured_rms_error_m": float(np.sqrt(np.mean(meas_err[:, r] ** 2))),
                    "prediction_max_error_m": float(np.nanmax(pred_err[:, r])),
                }
                if keep_series:
                    res["series"] = {
                        "t": np.round(times, 5).tolist(),
                        "error_m": np.round(err[:, r], 6).tolist(),
                        "measured_error_m": np.round(meas_err[:, r], 6).tolist(),
                    }
                results.append(res)
    return results


def summarise(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (controller, delay): mean and worst over seeds."""
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for r in results:
        groups.setdefault((r["controller"], r["delay_ms"]), []).append(r)
    rows = []
    for (nm, d), rs in groups.items():
        mx = np.array([r["max_error_m"] for r in rs])
        rms = np.array([r["rms_error_m"] for r in rs])
        fin = np.array([r["final_error_m"] for r in rs])
        fh = np.array([abs(r["final_heading_error_rad"]) for r in rs])
        mmx = np.array([r["measured_max_error_m"] for r in rs])
        pmx = np.array([r.get("prediction_max_error_m", np.nan) for r in rs])
        ttg = [r["time_to_goal_s"] for r in rs]
        reached = [x for x in ttg if x is not None]
        rows.append({
            "controller": nm, "delay_ms": d, "runs": len(rs),
            "max_error_m_mean": float(mx.mean()), "max_error_m_worst": float(mx.max()),
            "rms_error_m_mean": float(rms.mean()), "final_error_m_mean": float(fin.mean()),
            "final_heading_error_rad_mean": float(fh.mean()),
            "measured_max_error_m_mean": float(mmx.mean()),
            "prediction_max_error_m_mean": float(pmx.mean()),
            "prediction_max_error_m_worst": float(pmx.max()),
            "reached": len(reached),
            "time_to_goal_s_mean": float(np.mean(reached)) if reached else None,
        })
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The summary as a text table in cm and degrees."""
    head = (
        f"{'controller':<10} {'delay ms':>8} {'runs':>4} {'max cm':>8} {'worst cm':>9} "
        f"{'rms cm':>7} {'final cm':>8} {'final deg':>9} {'meas max cm':>11} {'at goal':>7} "
        f"{'t_goal s':>8}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        ttg = r["time_to_goal_s_mean"]
        lines.append(
            f"{r['controller']:<10} {r['delay_ms']:>8.0f} {r['runs']:>4} "
            f"{r['max_error_m_mean'] * 100:>8.2f} {r['max_error_m_worst'] * 100:>9.2f} "
            f"{r['rms_error_m_mean'] * 100:>7.2f} {r['final_error_m_mean'] * 100:>8.2f} "
            f"{math.degrees(r['final_heading_error_rad_mean']):>9.2f} "
            f"{r['measured_max_error_m_mean'] * 100:>11.2f} {r['reached']:>3}/{r['runs']:<3} "
            f"{'-' if ttg is None else f'{ttg:.2f}':>8}"
        )
    return "\n".join(lines)


def plot_results(results: list[dict[str, Any]], path: str, title: str = "") -> None:
    """Fig. 5 style: tracking error vs time, one panel per controller, one line per delay
    (first seed; solid for the first delay, dashed for the second, then dotted...)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["controller"] for r in results))
    delays = list(dict.fromkeys(r["delay_ms"] for r in results))
    first_seed = min(r["seed"] for r in results)
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.1 * len(names)), sharex=True,
                             squeeze=False)
    styles = ["-", "--", ":", "-."]
    for ax, nm in zip(axes[:, 0], names, strict=True):
        for di, d in enumerate(delays):
            for r in results:
                if r["controller"] == nm and r["delay_ms"] == d and r["seed"] == first_seed:
                    s = r["series"]
                    ax.plot(s["t"], np.asarray(s["error_m"]) * 100, styles[di % 4], color="k",
                            lw=1.2, label=f"{d:.0f} ms")
        ax.set_ylabel("error (cm)")
        ax.set_title(nm, fontsize=10, loc="left")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
