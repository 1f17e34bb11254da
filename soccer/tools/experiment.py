"""The paper's experiment, offline: pure simulation of controllers x delays x seeds.

Every run of one call is a slot of one `soccer.control.loop.ControlLoop`, the loop the
control service runs (supervisor, planner, predictors, controllers; parameters from
soccer/control/params.py), simulated side by side (one vectorised plant for all runs, one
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
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid import AvoidParams
from soccer.control.controllers import CONTROLLER_NAMES, ControlParams
from soccer.control.loop import ControlLoop, LoopParams
from soccer.control.params import LONG_DELAY_S, loop_params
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
    settle_s: float = 3.0  # simulated time after the reference has reached the goal (see
    # `settle_time`: at delays over params.LONG_DELAY_S at least 2 x delay + 2 s)
    goal_tol_m: float = 0.02  # "at goal" in the results
    goal_tol_rad: float = math.radians(5.0)
    # the supervisor's holding tolerance: 0 keeps controlling while the robot settles (the
    # live bench tightens the service's 3 cm the same way, soccer/tools/bench/live.py)
    hold_tol_m: float = 0.0
    hold_tol_rad: float = 0.0
    stale_age_s: float = 0.25  # the supervisor's staleness margin beyond the delay, s
    reapproach_m: float = 0.02  # the supervisor's re-approach distance (SupervisorParams), m
    slow_down: bool = True  # cap the reference speed at long delays (params.delay_speed_cap)
    robot: RobotParams = field(default_factory=RobotParams)
    avoid: str = "orca"  # the service's avoidance (every run alone on its world: no effect)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["start_deg"] = math.degrees(self.start[2])
        d["goal_deg"] = math.degrees(self.goal[2])
        return d


def experiment_params(
    sc: Scenario, params: ControlParams | None = None, delay_s: float | None = None
) -> LoopParams:
    """The loop parameters of the scenario at one delay (default its largest), from the same
    function the control service uses (soccer/control/params.py): the robot model, the
    delay, the scenario's reference limits and holding tolerance."""
    robot = replace(sc.robot, slip=sc.slip)
    base = params or ControlParams()
    act = sc.actuation_delay_s if sc.actuation_known else 0.0
    if params is not None and not sc.actuation_known:
        act = params.actuation_delay_s
    if not 0.0 <= sc.actuation_delay_s < sc.control_period_s:
        raise ValueError(f"actuation delay must be in [0, T), got {sc.actuation_delay_s}")
    return loop_params(
        robot,
        period_s=sc.control_period_s,
        expected_delay_s=max(sc.delays_s) if delay_s is None else delay_s,
        stale_age_s=sc.stale_age_s,
        goal_tol_m=sc.hold_tol_m,
        goal_tol_rad=sc.hold_tol_rad,
        controller=sc.controllers[0],
        actuation_delay_s=act,
        ref_max_speed=sc.ref_max_speed,
        ref_max_accel=sc.ref_max_accel,
        control=base,
        slow_down=sc.slow_down,
        reapproach_m=sc.reapproach_m,
        avoid=None if sc.avoid == "off" else AvoidParams(method=sc.avoid),
    )


class RunStreams:
    """A Generator stand-in whose draws of M rows come one row from each of M generators:
    every run (delay, seed) has its own random stream, seeded by (stream, seed, delay in
    us) only, so a run draws the same slip, pose noise and command loss whichever other
    delays and seeds share the call (`--delays-ms 150` alone and `150,800,2000` give the
    150 ms runs the same numbers; `--seed 5 --seeds 1` is seed 5 of `--seeds 10`)."""

    def __init__(self, stream: int, seeds: list[int], delays_s: list[float]) -> None:
        self.gens = [np.random.default_rng([stream, int(s), int(round(d * 1e6))])
                     for s, d in zip(seeds, delays_s, strict=True)]

    def _check(self, m: int) -> None:
        if m != len(self.gens):
            raise ValueError(f"{m} rows drawn from {len(self.gens)} run streams")

    def standard_normal(self, shape: tuple[int, ...]) -> FloatArray:
        self._check(shape[0])
        return np.stack([g.standard_normal(shape[1:]) for g in self.gens])

    def random(self, n: int) -> FloatArray:
        self._check(n)
        return np.array([g.random() for g in self.gens])

    def standard_normal_rows(self, rows: NDArray[np.bool_], shape: tuple[int, ...]) -> FloatArray:
        """Draws of `shape` for the rows set in `rows` (M,) only, from their own streams."""
        self._check(rows.shape[0])
        return np.stack([self.gens[j].standard_normal(shape) for j in np.flatnonzero(rows)])


class CommonNoise:
    """Common random numbers: a Generator stand-in whose draws for N = copies x M rows are M
    draws repeated `copies` times, so every controller's run of one (delay, seed) sees the
    same wheel slip, pose noise and command loss (rows ci * M + j). Controllers are then
    compared on equal terms, not through different noise draws (docs/control.md)."""

    def __init__(self, rng: np.random.Generator | RunStreams, copies: int) -> None:
        self.rng, self.copies = rng, copies

    def _shape(self, shape: tuple[int, ...]) -> tuple[int, ...]:
        if shape[0] % self.copies:
            raise ValueError(f"{shape[0]} rows are not {self.copies} equal copies")
        return (shape[0] // self.copies, *shape[1:])

    def _tile(self, z: FloatArray) -> FloatArray:
        return np.tile(z, (self.copies,) + (1,) * (z.ndim - 1))

    def standard_normal(self, shape: tuple[int, ...]) -> FloatArray:
        return self._tile(self.rng.standard_normal(self._shape(tuple(shape))))

    def random(self, n: int) -> FloatArray:
        return self._tile(self.rng.random(self._shape((n,))[0]))

    def standard_normal_rows(self, rows: NDArray[np.bool_], shape: tuple[int, ...]) -> FloatArray:
        """Draws for the rows set in `rows` (N,): the copies' masks must be equal (the same
        delays), each copy gets the same draws."""
        m = self._shape((rows.shape[0],))[0]
        first = rows[:m]
        if not (rows.reshape(self.copies, m) == first).all():
            raise ValueError("rows of the copies differ")
        draw = getattr(self.rng, "standard_normal_rows", None)
        z = (draw(first, shape) if draw is not None
             else self.rng.standard_normal((int(first.sum()), *shape)))
        return self._tile(z)


def run_noise(sc: Scenario, stream: int) -> np.random.Generator:
    """The noise of every row of `run_experiment` (controller, delay, seed): one stream per
    (delay, seed) (`RunStreams`), shared by the controllers (`CommonNoise`). stream 0: the
    plant's slip and the command loss; 1: the camera's pose noise."""
    S = int(sc.seeds)
    seeds = [sc.seed + si for _ in sc.delays_s for si in range(S)]
    delays = [d for d in sc.delays_s for _ in range(S)]
    return cast(np.random.Generator,
                CommonNoise(RunStreams(stream, seeds, delays), len(sc.controllers)))


def settle_time(sc: Scenario) -> float:
    """Simulated time after the (slowest) reference has ended, s: `settle_s`, and beyond
    `LONG_DELAY_S` at least 2 x delay + 2 s, long enough for the camera to show where the
    robot stopped, a re-approach to run (SupervisorParams.reapproach_m) and the camera to
    show its result."""
    d = max(sc.delays_s)
    return sc.settle_s if d <= LONG_DELAY_S else max(sc.settle_s, 2.0 * d + 2.0)


def experiment_loops(
    sc: Scenario, params: ControlParams | None = None
) -> list[tuple[NDArray[np.int64], ControlLoop]]:
    """The experiment's `ControlLoop`s, one per delay, each as the control service would run
    at that delay (`SOCCER_DELAY_MS`). Result row r = (controller ci, delay di, seed si) in
    that nesting order; loop di holds rows (ci, di, *) as its slots, each on its own field
    (world), the scenario's goal set for every slot. Returns [(rows, loop)] per delay."""
    names, D, S = list(sc.controllers), len(sc.delays_s), int(sc.seeds)
    out = []
    for di, d in enumerate(sc.delays_s):
        rows = np.array([ci * D * S + di * S + si for ci in range(len(names))
                         for si in range(S)], dtype=np.int64)
        loop = ControlLoop(rows.tolist(), experiment_params(sc, params, d), world=rows.tolist())
        loop.set_goals(np.tile(np.asarray(sc.goal, float), (rows.size, 1)),
                       [nm for nm in names for _ in range(S)])
        out.append((rows, loop))
    return out


def run_experiment(
    sc: Scenario, params: ControlParams | None = None, *, keep_series: bool = True,
    keep_trace: bool = False,
) -> list[dict[str, Any]]:
    """Simulate every (controller, delay, seed) and return one result dict per run.

    The runs are the slots of `ControlLoop`s (one per delay; the loop the control service
    runs: the supervisor, the planner from the measured pose, the predictors, the
    controllers), fed by the simulated camera (soccer.simbot.sensor) and driving the
    simulated plant (soccer.kernel.robot.plant_step). keep_trace: add "trace" (per tick:
    t, the measured pose and t_capture fed to the loop, the wheel commands it returned) to
    every result.
    """
    loops = experiment_loops(sc, params)
    robot = loops[0][1].control_params.robot
    N = len(sc.controllers) * len(sc.delays_s) * int(sc.seeds)
    delay_rows = np.empty(N)
    for (rows, _), d in zip(loops, sc.delays_s, strict=True):
        delay_rows[rows] = d
    start = np.asarray(sc.start, float)
    goal = np.asarray(sc.goal, float)
    t_end = max(lp.params.planner.plan(start, goal, 0.0).t_end for _, lp in loops)
    T = sc.control_period_s
    K = int(math.ceil((t_end + settle_time(sc)) / T)) + 1
    times: FloatArray = np.arange(K, dtype=np.float64) * T
    rng = run_noise(sc, 0)
    sensor = SensorModel(
        sc.camera_fps, delay_rows, sc.noise_xy_m, sc.noise_theta_rad, run_noise(sc, 1),
        capacity=int((max(sc.delays_s) + 0.5) * max(sc.plant_hz, sc.camera_fps)) + 16,
    )
    plant = initial_state(np.tile(start, (N, 1)))
    sub = max(1, int(round(T * sc.plant_hz)))
    dt = T / sub
    applied = np.zeros((N, 2))
    held = applied  # what the wheels run on until the newest command arrives
    series = {k: np.empty((K, N)) for k in ("err", "meas", "head", "goal", "pred")}
    trace: dict[str, list[Any]] = {"t": [], "pose": [], "t_capture": [], "cmd": []}
    for k, t in enumerate(times):
        t = float(t)
        sensor.record(t, plant.pose)
        meas, tcap, _ = sensor.read(t)
        cmd, ref_now, ref_cap, yc = _tick_all(loops, t, meas, tcap)
        if keep_trace:
            for key, val in (("t", t), ("pose", meas), ("t_capture", tcap), ("cmd", cmd)):
                trace[key].append(val)
        series["err"][k] = np.hypot(*(ref_now[:, :2] - plant.pose[:, :2]).T)
        series["meas"][k] = np.hypot(*(ref_cap[:, :2] - meas[:, :2]).T)
        series["goal"][k] = np.hypot(*(goal[:2] - plant.pose[:, :2]).T)
        series["head"][k] = wrap_angle(goal[2] - plant.pose[:, 2])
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
        # |true position at t + T - Y_c(k+1)|: the estimate's error
        series["pred"][k] = np.hypot(*(plant.pose[:, :2] - yc[:, :2]).T)
        held = applied
    return _results(sc, times, series, trace if keep_trace else None, keep_series, t_end)


def _tick_all(
    loops: list[tuple[NDArray[np.int64], ControlLoop]], t: float, meas: FloatArray,
    tcap: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One tick of every loop on its rows: (wheel commands (N,2), reference at t (N,3),
    reference at each frame's capture time (N,3), Y_c(k+1) (N,3))."""
    n = len(meas)
    cmd = np.empty((n, 2))
    ref_now, ref_cap, yc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    for rows, loop in loops:
        res = loop.tick(t, meas[rows], tcap[rows], False)
        cmd[rows, 0], cmd[rows, 1] = res.omega_left, res.omega_right
        yc[rows] = res.compensated
        ref_now[rows] = loop.refs.sample(t)[0]
        ref_cap[rows] = loop.refs.sample(tcap[rows])[0]
    return cmd, ref_now, ref_cap, yc


def _results(
    sc: Scenario, times: FloatArray, ser: dict[str, FloatArray],
    trace: dict[str, list[Any]] | None, keep_series: bool, t_end: float,
) -> list[dict[str, Any]]:
    """One result dict per slot (see run_experiment)."""
    results = []
    err, meas_err, head_err, goal_pos_err = ser["err"], ser["meas"], ser["head"], ser["goal"]
    at_goal = (goal_pos_err <= sc.goal_tol_m) & (np.abs(head_err) <= sc.goal_tol_rad)
    S = int(sc.seeds)
    n_c = len(sc.delays_s) * S
    for ci, nm in enumerate(sc.controllers):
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
                    "prediction_max_error_m": float(np.nanmax(ser["pred"][:, r])),
                    "reference_end_s": t_end,
                }
                if keep_series:
                    res["series"] = {
                        "t": np.round(times, 5).tolist(),
                        "error_m": np.round(err[:, r], 6).tolist(),
                        "measured_error_m": np.round(meas_err[:, r], 6).tolist(),
                    }
                if trace is not None:
                    res["trace"] = {
                        "t": list(trace["t"]),
                        "pose": np.array([p[r] for p in trace["pose"]]),
                        "t_capture": np.array([c[r] for c in trace["t_capture"]]),
                        "cmd": np.array([c[r] for c in trace["cmd"]]),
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
